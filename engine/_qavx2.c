/* The quality kernel for AVX2 (x86-64 with GCC or clang; the module runs it only on a CPU that has
   AVX2), any pyramid. No FMA: contraction is off (setup.py), so it gives the baseline's bits. */
#define QK_TABLE qk_kernel_avx2
#define QK_NAME "avx2"
#define QK_AVX2
#include "_qvariant.h"
