"""The benchmark kernels against their numpy transcriptions (``reference_benchmarks``) on
seeded random states inside the barriers, and the sampled integral of PID and SMPID."""
from __future__ import annotations

import numpy as np
import pytest

import reference_benchmarks as ref
from ppc_controller_node.base import IntegralMemory
from ppc_controller_node.laws import make_law


def _states(law, rng, kb: float, n: int = 60):
    for _ in range(n):
        t = float(rng.uniform(0.0, 20.0))
        x_d = np.asarray(law.trajectory(t)[0])
        e = rng.normal(size=3)
        e *= kb * rng.uniform(0.0, 0.95) / np.linalg.norm(e)      # |e1| < kb
        yield t, x_d + e, rng.normal(scale=0.5, size=3), rng.normal(scale=0.01, size=3)


def _close(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert np.allclose(a, b, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(b).max())), (what, a, b)


@pytest.mark.parametrize("name, overrides", [
    ("pid", {}), ("pid", {"kp": [10.0, 20.0, 30.0], "ki": [1.0, 2.0, 3.0], "kd": [4.0, 5.0, 6.0]}),
    ("smpid", {}), ("smpid", {"boundary_layer": 0.5, "lambda1": [3.0, 4.0, 5.0]}),
    ("logblf", {}), ("tanblf", {}), ("tanblf", {"k1": 5.0, "k2": 9.0, "kb": 0.3})])
def test_benchmark_kernels_compute_their_textbook_laws(name, overrides):
    law = make_law(name, overrides)
    g = law.gains
    rng = np.random.default_rng(11)
    for t, q, qd, integral in _states(law, rng, getattr(g, "kb", 0.1)):
        if name in ("pid", "smpid"):
            # the integral as given: no time since the previous sample, so nothing is added
            mem = IntegralMemory(tuple(integral), (0.0, 0.0, 0.0))
            expected = getattr(ref, name)(g, law.trajectory, t, q, qd, integral)
        else:
            mem = law.initial_memory()
            expected = ref.blf(g, law.trajectory, t, q, qd, name[:3])
        u, _, _ = law.kernel(law.constants, mem, t, 0.0, tuple(q), tuple(qd), law.trajectory(t))
        _close(u, expected, f"{name} u")


@pytest.mark.parametrize("name", ["pid", "smpid"])
def test_the_error_integral_holds_each_sample_until_the_next(name):
    """int e advances by (t_k - t_{k-1}) e_{k-1}: the rectangle rule with the value held."""
    law = make_law(name)
    rng = np.random.default_rng(5)
    t, mem = 0.0, law.initial_memory()
    total = np.zeros(3)
    prev_e, prev_t = None, None
    for _ in range(50):
        dt = float(rng.uniform(1e-4, 0.05)) if prev_t is not None else 0.0
        t += dt
        q = np.asarray(law.trajectory(t)[0]) + rng.normal(scale=0.01, size=3)
        _, mem, _ = law.kernel(law.constants, mem, t, dt, tuple(q), (0.0, 0.0, 0.0),
                               law.trajectory(t))
        if prev_e is not None:
            total = total + dt * prev_e
        _close(mem.integral, total, "int e")
        prev_e, prev_t = np.asarray(mem.e_prev), t
