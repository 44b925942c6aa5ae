/* The quality kernel for the target's baseline instruction set, 5-sided pyramids (_qlayout.h). */
#define QK_TABLE qk_kernel_base5
#define QK_NAME "baseline/s5"
#define QK_SIDES 5
#include "_qvariant.h"
