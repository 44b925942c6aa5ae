/* The quality kernel for the target's baseline instruction set, any pyramid (_qlayout.h). */
#define QK_TABLE qk_kernel_base
#define QK_NAME "baseline"
#include "_qvariant.h"
