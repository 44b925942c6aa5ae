/* The quality kernel compiled for AVX2 (x86-64 with GCC or clang; _qlayout.h): the module uses it
   only on a CPU that has AVX2. No FMA: contraction is off (setup.py), so it gives the baseline's bits. */
#include <math.h>
#include <stdint.h>

#include "_qlayout.h"

#if QK_HAVE_AVX2
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2"))), apply_to = function)
#else
#pragma GCC target("avx2")
#endif
#define QK_TABLE qk_kernel_avx2
#define QK_ISA "avx2"
#include "_qvariant.h"
#if defined(__clang__)
#pragma clang attribute pop
#endif
#else
typedef int qk_no_avx2_variant; /* not x86 GCC/clang: the baseline only */
#endif
