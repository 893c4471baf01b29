"""The compiled kernels: one closed loop, three ways of running it, the same bits.

* the whole loop compiled (scenarios.backends._loop) against the same kernels stepped one sample at a
  time from Python (the nodes' path), for every law, with every fault stage and the inertia
  switch active;
* a run cut into blocks against one block;
* compiled against plain Python (NUMBA_DISABLE_JIT=1, in a subprocess).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fault_injector_node.faults import (Backlash, Bias, EffectivenessLoss, FaultConfig,
                                        FaultInjector, JointFaults)
from ppc_controller_node.laws import LAWS, make_law
from puma_sim_node import plant
from puma_sim_node.model import NOMINAL
from scenarios.backends._loop import COMPLETED, run_loop
from scenarios.backends.inprocess import simulate

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("t", "q", "qd", "u", "u_a", "e1", "diag")

ALL_FAULTS = FaultConfig((
    JointFaults(bias=Bias(0.05, "30*sin(q1*q2) + 19*cos(qd1*q2) + 0.1*max(u1, u2, 0)", 1),
                backlash=Backlash(2.0, 1.0, 0.5, 1)),
    JointFaults(effectiveness=EffectivenessLoss(0.1, 0.15, 10.0, 2)),
    JointFaults(backlash=Backlash(5.0, 1.2, 0.3, 3), bias=Bias(0.0, "exp(-t) * tanh(u3)", 3)),
))


def _plant_with_switch() -> plant.PlantConfig:
    drawn = plant.draw_uncertain_params(np.random.default_rng(3), 1.0)
    return plant.PlantConfig(substeps=2, uncertain_params=drawn, uncertainty_time_s=0.15)


@pytest.mark.parametrize("name", list(LAWS))
def test_compiled_loop_equals_the_kernels_stepped_sample_by_sample(name):
    law, cfg = make_law(name), _plant_with_switch()
    args = (cfg, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 5000.0, 0.3, ALL_FAULTS)
    compiled = simulate(law, *args)
    stepped = simulate(law, *args, on_sample=lambda *a: None)
    assert compiled.diverged_at_s is None and len(compiled.t) == 1500
    for f in FIELDS:
        assert np.array_equal(getattr(compiled, f), getattr(stepped, f), equal_nan=True), f
    assert compiled.final_state == stepped.final_state
    assert np.any(compiled.u_a != compiled.u)          # the faults did act


def test_a_run_cut_into_blocks_is_the_same_run():
    cfg = _plant_with_switch()
    whole_law, whole_inj = make_law("ppc"), FaultInjector(ALL_FAULTS)
    whole = run_loop(whole_law, whole_inj, cfg, (0.0,) * 3, (0.0,) * 3, 0.0, 0, 1000, 200_000,
                     1000.0)
    law, inj = make_law("ppc"), FaultInjector(ALL_FAULTS)
    q, qd, t, parts = (0.0,) * 3, (0.0,) * 3, 0.0, []
    for first, n in ((0, 137), (137, 500), (637, 363)):
        b = run_loop(law, inj, cfg, q, qd, t, first, n, 200_000, 1000.0)
        assert b.status == COMPLETED and b.done == n
        q, qd, t = b.q, b.qd, b.t_plant
        parts.append(b.arrays)
    for k, v in whole.arrays.items():
        assert np.array_equal(v, np.concatenate([p[k] for p in parts]), equal_nan=True), k
    assert (whole.q, whole.qd, whole.t_plant) == (q, qd, t)
    assert whole_law.memory == law.memory and whole_inj.memory == inj.memory


def test_compiled_loop_stops_at_divergence_like_the_plant_node():
    # the PC from 2 mm off its reference at 1 kHz: known to blow up (test_controllers)
    args = (plant.PlantConfig(), (0.002, -0.003, 0.001), (0.0,) * 3, 1000.0, 1.0)
    res = simulate(make_law("ppc"), *args)
    stepped = simulate(make_law("ppc"), *args, on_sample=lambda *a: None)
    assert res.diverged_at_s is not None and res.diverged_at_s == stepped.diverged_at_s
    assert len(res.t) == len(stepped.t) == round(res.diverged_at_s * 1000.0)
    assert res.final_state == stepped.final_state or not all(
        map(math.isfinite, res.final_state.qd))
    assert max(abs(v) for v in res.final_state.qd) > 1000.0 or not all(
        map(math.isfinite, res.final_state.qd))


def test_a_bias_that_turns_non_finite_is_an_error_naming_the_expression():
    faults = FaultConfig((JointFaults(bias=Bias(0.01, "log(q1 - t)", 1)), JointFaults(),
                          JointFaults()))
    for hook in (None, lambda *a: None):              # compiled loop and stepped kernels
        with pytest.raises(ValueError, match=r"joint_1\.bias\.expression 'log\(q1 - t\)'"):
            simulate(make_law("pid"), plant.PlantConfig(), (0.0,) * 3, (0.0,) * 3, 1000.0,
                     0.1, faults, on_sample=hook)


_PURE = """
import json, sys
import numpy as np
from fault_injector_node.faults import *
from ppc_controller_node.laws import make_law
from puma_sim_node import plant
from scenarios.backends.inprocess import simulate
sys.path.insert(0, {tests!r})
from test_kernels import ALL_FAULTS, _plant_with_switch
from test_kernels import _law
out = {{}}
for name in {laws!r}:
    r = simulate(_law(name), _plant_with_switch(), (0.01, -0.02, 0.005), (0.0, 0.0, 0.0),
                 5000.0, 0.04, ALL_FAULTS, on_sample=lambda *a: None)
    out[name] = [getattr(r, f).tobytes().hex() for f in {fields!r}]
print(json.dumps(out))
"""


def _law(name: str):
    """A law by name, with its default gains."""
    return make_law(name)


def test_compiled_kernels_give_the_bits_of_plain_python():
    laws = list(LAWS)                # from 1-2 cm off the reference (ppc_shaped's job among them)
    code = _PURE.format(tests=str(ROOT / "tests"), laws=laws, fields=FIELDS)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    res = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    pure = json.loads(res.stdout.splitlines()[-1])
    for name in laws:
        r = simulate(_law(name), _plant_with_switch(), (0.01, -0.02, 0.005), (0.0, 0.0, 0.0),
                     5000.0, 0.04, ALL_FAULTS)
        for f, hexed in zip(FIELDS, pure[name]):
            assert getattr(r, f).tobytes().hex() == hexed, (name, f)


def test_plant_step_takes_ints_and_numpy_scalars_as_the_same_floats():
    s_int = plant.step(plant.PlantState(0.0, (0, 1, 0), (0, 0, 0)), (1, 2, 3), 1e-3,
                       plant.PlantConfig())
    s_np = plant.step(plant.PlantState(0.0, tuple(np.array([0.0, 1.0, 0.0])), (0.0,) * 3),
                      tuple(np.array([1.0, 2.0, 3.0])), 1e-3, plant.PlantConfig())
    assert s_int == s_np and all(type(x) is float for x in s_int.q + s_int.qd)
    assert plant.PlantConfig().params is NOMINAL


def test_a_gain_change_at_run_time_reaches_the_kernel_and_keeps_the_memory():
    from ppc_controller_node.laws import make_gains
    law = make_law("pid")
    q, qd = (0.01, -0.02, 0.0), (0.0, 0.0, 0.0)
    law.update(0.0, q, qd)
    u_before, _ = law.update(0.001, q, qd)
    memory = law.memory
    law.gains = make_gains("pid", {"kp": [1600.0, 3000.0, 1000.0]})   # as ros2 param set does
    assert law.memory == memory
    twin = make_law("pid", {"kp": [1600.0, 3000.0, 1000.0]})
    twin.continue_after(1_000_000)            # the same previous sample (t = 1 ms) as law's
    twin.memory = memory
    u_after, _ = law.update(0.002, q, qd)
    assert u_after == twin.update(0.002, q, qd)[0] and u_after != u_before


def test_inprocess_recording_of_a_failing_bias_keeps_what_came_before(tmp_path):
    from scenarios.config import load_scenario, resolve
    from scenarios.backends.inprocess import record
    from scenarios.recording.mcap_io import PER_SAMPLE_TOPICS
    from graph_common.formats.mcap_reader import read_metadata, topic_counts
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\nduration_s: 1.0\ncontrol_rate_hz: 1000\ncontrollers: [pid]\n"
                 "faults:\n  joint_1:\n    bias: {start_s: 0.0, expression: \"log(0.3 - t)\"}\n")
    r = resolve(load_scenario(f), output_dir=str(tmp_path))
    with pytest.raises(ValueError, match=r"joint_1\.bias\.expression 'log\(0\.3 - t\)'"):
        record(r, "pid", tmp_path / "pid.mcap", block_samples=128)
    counts = topic_counts(tmp_path / "pid.mcap")             # closed: index and summary
    assert all(counts[t] == 300 for t in PER_SAMPLE_TOPICS), counts   # t = 0 .. 0.299 s
    assert read_metadata(tmp_path / "pid.mcap")["recording"]["complete"] is False


def test_an_edit_of_a_called_kernel_is_never_served_stale_from_the_cache(tmp_path):
    """numba keys a cached function on its own file; the project keys the whole cache on every
    core file (graph_common.compiling), so plant.advance follows an edit of model.py at once."""
    import shutil
    for pkg in ("graph_common", "puma_sim_node", "ppc_controller_node", "fault_injector_node"):
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    probe = ("import sys; sys.path.insert(0, %r)\n"
             "from puma_sim_node.plant import advance\nfrom puma_sim_node.model import NOMINAL\n"
             "print(repr(advance(NOMINAL, True, 1, (0.1, 0.2, 0.3), (0.0,) * 3, (1.0, 2.0, 3.0),"
             " 1e-3)), sum(advance.stats.cache_hits.values()))" % str(tmp_path))
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}

    def run() -> tuple[str, int]:
        out = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env, text=True,
                             capture_output=True, timeout=300, check=True).stdout.split()
        return " ".join(out[:-1]), int(out[-1])

    first, hits = run()
    again, hits_again = run()
    assert again == first and (hits, hits_again) == (0, 1)      # compiled, then from the cache
    model = tmp_path / "puma_sim_node" / "model.py"
    text = model.read_text()
    assert "    m33 = p.Im3 + p.I6 + 2.0 * p.I15\n" in text
    model.write_text(text.replace("    m33 = p.Im3 + p.I6 + 2.0 * p.I15\n",
                                  "    m33 = p.Im3 + p.I6 + 2.0 * p.I15 + 1.0\n"))
    edited, hits_edited = run()
    assert edited != first and hits_edited == 0                 # recompiled from the new source



def test_each_small_kernel_gives_the_bits_of_its_python_source_over_many_inputs():
    """Compiled against ``py_func`` (the same source run by CPython; callees stay compiled), on
    2000 random inputs each: catches an operation numba rounds differently (x ** 3 is x*x*x
    compiled but pow(x, 3) in Python: the reason for the rule in graph_common.compiling)."""
    from ppc_controller_node import ppc
    from ppc_controller_node.backstepping import LOG, TAN, coupling
    from ppc_controller_node.trajectory import trajectory_at
    from puma_sim_node import model
    rng = np.random.default_rng(9)
    cases = {
        ppc.minimum_jerk_blend: lambda: (rng.uniform(0, 5.0), 5.0),
        ppc.scaling_function: lambda: (rng.uniform(0, 5.0), rng.uniform(0.5, 9.0),
                                       rng.uniform(4.0, 6.0)),
        ppc.nussbaum: lambda: (int(rng.integers(0, 3)), rng.uniform(-6.0, 6.0)),
        coupling: lambda: (int(rng.choice([LOG, TAN])), 0.1, rng.uniform(0.0, 0.99)),
        trajectory_at: lambda: (rng.choice([1.0, 1 / (5 * math.pi)]), rng.uniform(0, 60.0)),
        plant.friction_disturbance: lambda: (tuple(rng.normal(size=3)),
                                             tuple(rng.normal(size=3))),
        model.mass_kernel: lambda: (NOMINAL, *rng.uniform(-4, 4, size=2)),
        model._mass_partials: lambda: (NOMINAL, *rng.uniform(-4, 4, size=2)),
        model.gravity_kernel: lambda: (NOMINAL, *rng.uniform(-4, 4, size=2)),
    }
    for kernel, draw in cases.items():
        for _ in range(2000):
            args = draw()
            assert kernel(*args) == kernel.py_func(*args), (kernel.py_func.__name__, args)


def test_a_blocks_signals_read_by_name_are_what_the_loop_computed():
    """The named columns of a block (BLOCK_COLUMNS) are the signals the loop stored: x_d and
    its derivatives the trajectory's at each sample, e1 = q - x_d, the measured state the true
    one without sensor faults, Gamma the fault state; an unknown signal is refused by name."""
    from ppc_controller_node.trajectory import by_name
    from scenarios.backends._loop import BLOCK_COLUMNS, block_signal
    law, inj = make_law("pid"), FaultInjector(ALL_FAULTS)
    b = run_loop(law, inj, _plant_with_switch(), (0.01,) * 3, (0.0,) * 3, 0.0, 0, 400, 200_000,
                 1000.0)
    assert b.status == COMPLETED and b.done == 400
    a = b.arrays
    assert {k: v.shape[1] for k, v in a.items()} == {k: len(c) for k, c in BLOCK_COLUMNS.items()}
    traj = by_name("slow")
    for k in (0, 199, 399):
        x, xd, xdd = traj(k * 200_000 * 1e-9)
        assert np.allclose(block_signal(a, "ref", "x_d")[k], x, rtol=0, atol=1e-12)
        assert np.allclose(block_signal(a, "ref", "xd_d")[k], xd, rtol=0, atol=1e-12)
        assert np.allclose(block_signal(a, "ref", "xdd_d")[k], xdd, rtol=0, atol=1e-12)
    assert np.array_equal(block_signal(a, "diag", "e1"), a["q"] - block_signal(a, "ref", "x_d"))
    assert np.array_equal(block_signal(a, "measured", "q"), a["q"])
    assert np.array_equal(block_signal(a, "measured", "qd"), a["qd"])
    assert block_signal(a, "diag", "xi").shape == (400, 1)
    assert np.all(block_signal(a, "g", "gamma1") <= 1.0)
    assert block_signal(a, "g", "gamma2").shape == (400, 3)
    with pytest.raises(ValueError, match="no signal 'x_dd'"):
        block_signal(a, "ref", "x_dd")


def test_a_direct_call_reads_every_array_as_the_kernel_does():
    """Direct skips numba's dispatch, but an array that is not the specialisation's (a strided
    view, another shape or dtype) still gets the kernel's answer, never memory read through
    the wrong strides."""
    from numba import njit
    from graph_common.compiling import Direct

    @njit
    def weigh(a):
        return a[0] + 10.0 * a[1] + 100.0 * a[2]
    direct = Direct(weigh)
    block = np.arange(24.0).reshape(3, 8)
    rows = [np.ascontiguousarray(block[:, 0]), block[:, 0], block.T[0], block[:, 1][::-1],
            np.ascontiguousarray(block[:, 0]).astype(np.float32), np.arange(3)]
    for a in rows + rows[::-1]:                  # each after each: the entry point is re-bound
        assert direct(a) == weigh.py_func(a), a
    assert np.array_equal(direct(block[:, :3].T.copy()), weigh.py_func(block[:, :3].T.copy()))
