// Storing a 0-1 float sample as the output type (build with -DOUT_T=uchar
// -DOUT_UCHAR, -DOUT_T=ushort -DOUT_USHORT, or neither for float).
// Integer outputs saturate and round half to even, like convert_*_sat_rte,
// written out by hand: the built-in costs as much as the interpolation on
// PoCL.  NaN stores as 0.
#include "builtins.h"
#ifndef OUT_T
#define OUT_T float
#endif

// The rounding: 2^23 + x (0 <= x <= 65535) holds x rounded half to even in
// the low bits of its mantissa.  One value differs from true rounding and is
// kept for the stored results' sake: x = 0.5 + 2^-24 stores 0 (the earlier
// spelling, (int)(x + 0.5) less one on an odd tie, saw 1.0 = x + 0.5 rounded
// as a tie).  Checked against it on all 2^32 floats, both types.
#define STORE_MAGIC 8388608.0f
#define STORE_QUIRK 0x1.000002p-1f

inline int round_half_even_sat(float x, const float top)
{
    x = FMIN(FMAX(x, 0.0f), top);  // fmax(NaN, 0) is 0
    return (int)(as_uint(x + STORE_MAGIC) & 0xffffu) - (x == STORE_QUIRK);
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

#if defined(OUT_UCHAR) || defined(OUT_USHORT)
// store_value of four samples at once, as the low bits of each lane.
inline uint4 store_bits4(const float4 v)
{
#if defined(OUT_UCHAR)
    const float4 top = (float4)(255.0f);
#else
    const float4 top = (float4)(65535.0f);
#endif
    const float4 x = fmin4(fmax4(v * top, (float4)(0.0f)), top);
    return as_uint4(x + (float4)(STORE_MAGIC)) + as_uint4(x == (float4)(STORE_QUIRK));
}
#endif
