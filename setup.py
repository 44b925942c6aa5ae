"""The compiled modules (C99): the quality kernel gripdesign.engine._qkernel, the search's box queries
_boxq, the pose search's polish _polish, the riser corridor's triangle clipping _clip and the collision
checks' separating-plane proofs _proofs; everything else is in pyproject.toml.

`pip install .` compiles engine/_qkernel.c (the CPython module), engine/_qbase.c and engine/_qavx2.c
(the kernel of engine/_qscan.h, _qloop.h and _qvariant.h, once for the target's baseline and once
for AVX2, which the module picks at import where the CPU has it; engine/_qlayout.h) with the C
compiler Python was built with, in about 5 s. A build that fails stops the install with the
compiler's message: there is no slower fallback. Flags (pyproject.toml explains the choice, with
figures):

- -O3: GCC 12 vectorises loops (the pair scans) only at -O3; -O2 measured 1.2x (box-like) to 1.4x
  (bottle-like) slower single-thread. -O3 only reorders instructions, never IEEE operations.
- -ffp-contract=off: no fused multiply-add contraction, which GCC (GNU C mode) and clang would
  otherwise do where the target has FMA; every value is then the IEEE double result of the formula
  as written, the same bits on every machine. No -ffast-math or any flag that reassociates or
  drops IEEE semantics (_qlayout.h refuses to compile under __FAST_MATH__).
- -fno-math-errno: sqrt need not set errno (only a negative argument would, which the kernel never
  takes: its square roots are of sums of squares); this changes no value, only lets sqrt be one
  instruction, which is what lets the pair scans vectorise.
- -std=c99: the language the kernel is written in.
"""
from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

UNIX_FLAGS = ["-std=c99", "-O3", "-ffp-contract=off", "-fno-math-errno"]
MSVC_FLAGS = ["/O2", "/fp:precise"]  # /fp:precise: IEEE semantics, no contraction (MSVC's default without /fp:contract)


class BuildExt(build_ext):
    """build_ext with the kernel's flags for the compiler in use (gcc/clang or MSVC)."""

    def build_extensions(self):
        flags = MSVC_FLAGS if self.compiler.compiler_type == "msvc" else UNIX_FLAGS
        for ext in self.extensions:
            ext.extra_compile_args = flags + list(ext.extra_compile_args or [])
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "gripdesign.engine._qkernel",
            sources=["engine/_qkernel.c", "engine/_qbase.c", "engine/_qbase5.c", "engine/_qavx2.c", "engine/_qavx2_5.c"],
            depends=["engine/_qlayout.h", "engine/_qscan.h", "engine/_qloop.h", "engine/_qvariant.h"],
        ),
        Extension("gripdesign.engine._boxq", sources=["engine/_boxq.c"], depends=["engine/_boxdfs.h"]),  # the search's box queries
        Extension("gripdesign.engine._polish", sources=["engine/_polish.c"]),  # the pose search's Nelder-Mead polish
        Extension("gripdesign.engine._clip", sources=["engine/_clip.c"]),  # the riser corridor's triangle clipping
        Extension("gripdesign.engine._proofs", sources=["engine/_proofs.c"]),  # collide.py's separating-plane proofs
    ],
    cmdclass={"build_ext": BuildExt},
)
