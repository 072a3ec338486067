// Storing a 0-1 float sample as the output type (build with -DOUT_T=uchar
// -DOUT_UCHAR, -DOUT_T=ushort -DOUT_USHORT, or neither for float).
// Integer outputs saturate and round half to even, like convert_*_sat_rte,
// written out by hand: the built-in costs as much as the interpolation on
// PoCL.  NaN stores as 0.
#include "builtins.h"
#ifndef OUT_T
#define OUT_T float
#endif

inline int round_half_even_sat(float x, const float top)
{
    x = FMIN(FMAX(x, 0.0f), top);  // fmax(NaN, 0) is 0
    const float shifted = x + 0.5f;  // exact below 2^22
    const int r = (int)shifted;
    return r - ((r & 1) & ((float)r == shifted));
}

inline OUT_T store_value(const float v)
{
#if defined(OUT_UCHAR)
    return (uchar)round_half_even_sat(v * 255.0f, 255.0f);
#elif defined(OUT_USHORT)
    return (ushort)round_half_even_sat(v * 65535.0f, 65535.0f);
#else
    return v;
#endif
}
