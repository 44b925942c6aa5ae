/* The quality kernel compiled for the target's baseline instruction set (_qlayout.h). */
#define QK_TABLE qk_kernel_base
#define QK_ISA "baseline"
#include "_qvariant.h"
