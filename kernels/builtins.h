// Maths that compiles to inline instructions.  Clang's builtins become LLVM
// intrinsics; PoCL's library versions of the same functions are calls, which
// cost time on the hot paths and stop its compiler from vectorising.  The host
// defines PIXMIG_POCL on PoCL only: other compilers, clang-based GPU ones too,
// get the standard OpenCL functions, whose rounding the build options set.
#ifndef PIXMIG_BUILTINS_H
#define PIXMIG_BUILTINS_H
#if defined(__clang__) && defined(PIXMIG_POCL)
#define SQRT __builtin_sqrtf
#define FABS __builtin_fabsf
#define FMAX __builtin_fmaxf
#define FMIN __builtin_fminf
#define FLOOR __builtin_floorf
#define CEIL __builtin_ceilf
#define FMA __builtin_fmaf
#else
#define SQRT sqrt
#define FABS fabs
#define FMAX fmax
#define FMIN fmin
#define FLOOR floor
#define CEIL ceil
#define FMA fma
#endif
#define CLAMPF(x, lo, hi) FMIN(FMAX((x), (lo)), (hi))
// Unrolling measured on PoCL only: a GPU compiler keeps its own judgement
// (a long loop unrolled may cost it registers).
#if defined(__clang__) && defined(PIXMIG_POCL)
#define POCL_UNROLL _Pragma("unroll")
#else
#define POCL_UNROLL
#endif
// Integer min, max and clamp are library calls on PoCL too.  The ternary
// also works lane-wise on integer vectors.
#define IMIN(a, b) ((a) < (b) ? (a) : (b))
#define IMAX(a, b) ((a) > (b) ? (a) : (b))
#define ICLAMP(x, lo, hi) IMIN(IMAX((x), (lo)), (hi))
// fmax / fmin lane by lane (no NaN differences: the same maxNum per lane).
inline float3 fmax3(const float3 a, const float3 b)
{
    return (float3)(FMAX(a.x, b.x), FMAX(a.y, b.y), FMAX(a.z, b.z));
}
inline float4 fmax4(const float4 a, const float4 b)
{
    return (float4)(FMAX(a.x, b.x), FMAX(a.y, b.y), FMAX(a.z, b.z), FMAX(a.w, b.w));
}
inline float4 fmin4(const float4 a, const float4 b)
{
    return (float4)(FMIN(a.x, b.x), FMIN(a.y, b.y), FMIN(a.z, b.z), FMIN(a.w, b.w));
}
#endif
