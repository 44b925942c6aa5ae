"""The compiled quality kernel, gripdesign.engine._qkernel (C99); everything else is in pyproject.toml.

`pip install .` compiles engine/_qkernel.c (which includes engine/_qscan.h and engine/_qloop.h) with
the C compiler Python was built with. A build that fails stops the install with the compiler's
message: there is no slower fallback. Flags (pyproject.toml explains the choice, with figures):

- -O3: the candidate loop's small fixed-size loops unroll and inline into one function.
- -ffp-contract=off: no fused multiply-add contraction, which GCC (GNU C mode) and clang would
  otherwise do where the target has FMA; every value is then the IEEE double result of the formula
  as written, the same bits on every machine. No -ffast-math or any flag that reassociates or
  drops IEEE semantics (_qscan.h refuses to compile under __FAST_MATH__).
- -fno-math-errno: sqrt need not set errno (it never can here: arguments are >= 0 or NaN); this
  changes no value, only lets sqrt be one instruction, including in the vectorised pair scans.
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
            sources=["engine/_qkernel.c"],
            depends=["engine/_qscan.h", "engine/_qloop.h"],
        )
    ],
    cmdclass={"build_ext": BuildExt},
)
