// Maths that compiles to inline instructions.  Clang's builtins become LLVM
// intrinsics; PoCL's library versions of the same functions are calls, which
// cost time on the hot paths and stop its compiler from vectorising.  Other
// compilers get the standard OpenCL functions.
#ifndef PIXMIG_BUILTINS_H
#define PIXMIG_BUILTINS_H
#ifdef __clang__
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
#endif
