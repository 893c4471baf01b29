"""The one place that says how the float kernels are compiled.

``@jit`` is numba's ``njit`` with the on-disk cache on (compiled once per source version, then
loaded in every process) and without fast-math, so every kernel does IEEE double arithmetic in
the order written: compiled code and the same function run as plain Python
(``NUMBA_DISABLE_JIT=1``, or ``kernel.py_func``) give bit-identical results, which the tests
check. ``jit_numpy_errors`` is the same with numpy's error model (x / 0 gives inf, no
exception), for code that must never raise inside a compiled loop.
"""
from __future__ import annotations

from numba import njit

jit = njit(cache=True)
jit_numpy_errors = njit(cache=True, error_model="numpy")


def floats3(v) -> tuple[float, float, float]:
    """A 3-vector as a tuple of Python floats: the kernels' argument type (an int or numpy
    scalar would make numba compile another specialisation)."""
    return (float(v[0]), float(v[1]), float(v[2]))
