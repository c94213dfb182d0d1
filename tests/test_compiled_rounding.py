"""The compiled kernels round the same way wherever and whenever they were compiled.

numba's fast-math flags let LLVM choose the rounding: ``"reassoc"`` reorders sums by the
buffers' memory alignment, ``"contract"`` fuses multiply-adds where it chooses, and it
chose differently in the copy of a kernel inlined into its caller in the process that
compiled it and in the copy loaded from numba's cache. Measured on a 40-fibre turbulent
rigid population with the interpolation along chains (7f05b54): the compiling process
and a process loading the same cache disagreed in the last digits, so a sweep variant
differed from the single run in CI by 1e-14. Without the flags the two agreed to the bit,
as did a process that compiled the fused step against the other kernels' cached copies.
The fused multiply-adds of the 3D chain sweep are explicit (:func:`fibre_core.block3.fma`).
"""

from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

import numpy as np
from numba import njit
from numba.core.registry import CPUDispatcher

import fibre_core
from fibre_core.block3 import fma


def _kernels():
    for info in pkgutil.iter_modules(fibre_core.__path__):
        module = importlib.import_module(f"fibre_core.{info.name}")
        for name, obj in vars(module).items():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == module.__name__:
                yield f"{module.__name__}.{name}", obj


def test_no_kernel_lets_the_compiler_choose_its_rounding():
    kernels = dict(_kernels())
    sources = Path(fibre_core.__file__).parent.glob("*.py")
    decorated = sum(len(re.findall(r"^@njit", p.read_text(), re.M)) for p in sources)
    assert len(kernels) == decorated  # every kernel of the package was found
    flagged = {n: k.targetoptions["fastmath"] for n, k in kernels.items()
               if k.targetoptions.get("fastmath")}  # fmt: skip
    assert not flagged, f"fast-math flags (rounding chosen by the compiler): {flagged}"


@njit(cache=False)
def _fma(a, b, c):
    return fma(a, b, c)


def test_fma_rounds_once():
    x = 1.0 + 2.0**-30  # x^2 = 1 + 2^-29 + 2^-60: the last term is lost by a rounded product
    assert x * x - (1.0 + 2.0**-29) == 0.0
    assert _fma(x, x, -(1.0 + 2.0**-29)) == 2.0**-60
    assert _fma(2, 3.0, 1) == 7.0  # integer arguments are converted
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 1000))
    np.testing.assert_allclose(
        [_fma(*v) for v in zip(a, b, c, strict=True)], a * b + c, rtol=1e-15, atol=1e-15
    )
