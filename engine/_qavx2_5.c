/* The quality kernel for AVX2, 5-sided pyramids (see _qavx2.c and _qlayout.h). */
#define QK_TABLE qk_kernel_avx2_5
#define QK_NAME "avx2/s5"
#define QK_AVX2
#define QK_SIDES 5
#include "_qvariant.h"
