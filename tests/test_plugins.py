"""Plug-in control laws: a law written outside the tree runs on every backend with the same
samples, is scored like a built-in one, and is refused clearly when it is not a law; the
shipped computed-torque law (registered as an entry point) cancels the model it knows."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import importable
from ppc_controller_node.laws import check_law, gain_overrides, label, make_gains, make_law
from ppc_controller_node.plugin import PluginLaw, PluginShell
from test_e2e import RUN, joint_state_payloads

USER_LAW = '''
from dataclasses import dataclass
from ppc_controller_node.plugin import PluginLaw

@dataclass(frozen=True)
class PdGains:
    kp: tuple[float, float, float] = (900.0, 1600.0, 600.0)
    kd: tuple[float, float, float] = (90.0, 160.0, 50.0)

class Pd(PluginLaw):
    label = "MyPD"
    Gains = PdGains
    EXTRA = ("norm_u",)

    def update(self, t_s, dt_s, q, qd, ref):
        x, xd, _ = ref
        g = self.gains
        u = tuple(g.kp[i] * (x[i] - q[i]) + g.kd[i] * (xd[i] - qd[i]) for i in range(3))
        return u, {"norm_u": sum(v * v for v in u) ** 0.5}
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """A module ``mylaws`` in a folder outside the tree, importable here and in children."""
    folder = tmp_path / "user"
    folder.mkdir()
    (folder / "mylaws.py").write_text(USER_LAW)
    importable(monkeypatch, folder)
    return folder


def test_a_law_from_outside_the_tree_runs_on_every_backend_with_the_same_samples(
        procs, tmp_path, user_module):
    f = tmp_path / "plug.yaml"
    f.write_text("name: plug\nduration_s: 0.4\ncontrol_rate_hz: 2000\n"
                 "controllers: ['mylaws:Pd', ctc]\n"
                 "gains: {'mylaws:Pd': {kp: [1000.0, 1700.0, 650.0]}}\n"
                 "faults: {joint_1: {bias: {start_s: 0.2, expression: '5*sin(t)'}}}\n")
    env = {**procs.env, "PYTHONPATH": f"{user_module}:{procs.env.get('PYTHONPATH', '')}"}
    payloads = {}
    for backend in ("inprocess", "composed", "processes"):
        out = tmp_path / backend
        p = procs.start(RUN + [str(f), "--backend", backend, "--out", str(out)], env=env)
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stdout + stderr
        assert "MyPD" in stdout and "CTC" in stdout                   # the score table
        summary = json.loads((out / "summary.json").read_text())
        assert [r["controller"] for r in summary["runs"]] == ["mylaws:Pd", "ctc"]
        assert all(r["status"] == "completed" and r["samples"] == 800 for r in summary["runs"])
        assert (out / "plug_norm.png").stat().st_size > 10_000           # the figures
        meta = json.loads((out / "logs" / "mylaws.Pd" / "run.json").read_text())["metadata"]
        assert meta["scenario"]["gains"]["mylaws:Pd"]["kp"] == [1000.0, 1700.0, 650.0]
        payloads[backend] = [joint_state_payloads(out / f"{c}.mcap") for c in ("mylaws.Pd", "ctc")]
        # no colon in a file name; the recording says which law it holds
        assert not [f for f in out.rglob("*") if ":" in f.name], list(out.rglob("*:*"))
        from graph_common import conventions as rc
        from graph_common.formats.mcap_reader import read_metadata, read_tapes
        assert read_metadata(out / "mylaws.Pd.mcap")["scenario"]["controller"] == "mylaws:Pd"
        # its EXTRA under its own name: in every diagnostics message, and in summary.json
        diag = read_tapes(out / "mylaws.Pd.mcap", [], diagnostics=(
            rc.TOPIC_CONTROLLER_DIAGNOSTICS,))[rc.TOPIC_CONTROLLER_DIAGNOSTICS]
        u = read_tapes(out / "mylaws.Pd.mcap", [rc.TOPIC_EFFORT_COMMAND])[
            rc.TOPIC_EFFORT_COMMAND].effort
        assert diag.law == "mylaws:Pd" and diag.names[-1] == "norm_u" and len(diag.t_ns) == 800
        np.testing.assert_allclose(diag.column("norm_u"), np.linalg.norm(u, axis=1), rtol=1e-12)
        assert (diag.column("bound_gamma1") == 0.1).all()          # the scenario's bound
        extra = summary["runs"][0]["extra"]["norm_u"]
        assert extra["max"] == pytest.approx(np.linalg.norm(u, axis=1).max(), rel=1e-12)
        assert set(summary["runs"][1]["extra"]) == {"norm_e_dot"}         # ctc's EXTRA
    assert payloads["inprocess"] == payloads["composed"] == payloads["processes"]


def test_computed_torque_cancels_the_model_it_knows():
    """On the nominal plant without friction, u = M(ẍd + Kd ė + Kp e) + C q̇ + G leaves the
    error loop ë + Kd ė + Kp e = 0 but for the zero-order hold: from e(0) = 0 the error stays
    at the hold's size; the diagnostics carry ‖ė‖."""
    from puma_sim_node import plant
    from scenarios.backends.inprocess import simulate
    law = make_law("ctc")
    res = simulate(law, plant.PlantConfig(friction=False), (0.0,) * 3, (0.0,) * 3, 5000.0, 5.0)
    assert res.diverged_at_s is None and np.abs(res.e1).max() < 1e-6
    with_friction = simulate(law, plant.PlantConfig(), (0.0,) * 3, (0.0,) * 3, 5000.0, 5.0)
    assert np.abs(with_friction.e1).max() > 10 * np.abs(res.e1).max()   # what it cannot know
    _, d = law.update(5.0 + 1e-3, (0.1, 0.0, 0.0), (0.0, 0.2, 0.0))
    assert d.extra["norm_e_dot"] > 0 and label("ctc") == "CTC"


def test_the_compiled_computed_torque_gives_the_bits_of_the_plain_python_one():
    """``ctc`` (ComputedTorqueKernel, compiled loop) and the walk-through's plain-Python
    ComputedTorque (stepped as a plug-in) run the same law: identical samples through faults,
    the sensor path and the inertia switch."""
    from ppc_controller_node.ctc import ComputedTorque, ComputedTorqueKernel
    from scenarios.backends.inprocess import simulate
    from scenarios.config import SCENARIO_DIR, load_scenario, resolve
    for scen, horizon in (("fault", 31.0), ("sensor_noise", 1.0), ("inertia_uncertainty", 11.0)):
        r = resolve(load_scenario(SCENARIO_DIR / f"{scen}.yaml"), output_dir="/tmp/unused")
        args = (r.plant, (0.01, -0.01, 0.02), (0.0,) * 3, 1000.0, horizon, r.faults)
        fast = simulate(make_law("ctc"), *args, sensors=r.sensors)
        plain = simulate(make_law("ppc_controller_node.ctc:ComputedTorque"), *args,
                         sensors=r.sensors)
        assert isinstance(make_law("ctc"), ComputedTorqueKernel)
        assert isinstance(make_law("ppc_controller_node.ctc:ComputedTorque").law, ComputedTorque)
        for f in ("q", "qd", "u", "u_a", "diag"):
            assert getattr(fast, f).tobytes() == getattr(plain, f).tobytes(), (scen, f)


def test_the_shell_keeps_time_in_order_and_refuses_too_many_diagnostics():
    law = make_law("ctc")
    law.update(0.1, (0.0,) * 3, (0.0,) * 3)
    with pytest.raises(ValueError, match="time must increase"):
        law.update(0.1, (0.0,) * 3, (0.0,) * 3)
    law.reset()
    law.update(0.0, (0.0,) * 3, (0.0,) * 3)            # back at t = 0

    class Chatty(PluginLaw):
        EXTRA = ("a", "b", "c", "d", "e")
    with pytest.raises(ValueError, match=r"EXTRA: at most 4 diagnostics"):
        PluginShell(Chatty(None, law.trajectory), "x:Chatty")


@pytest.mark.parametrize("name, problem", [
    ("nosuchmodule:Law", "cannot import 'nosuchmodule': ModuleNotFoundError"),
    ("math:pi", "math:pi is not a PluginLaw subclass"),
    ("lqr", "not one of"),
    ("ppc_controller_node.plugin:PluginShell", "is not a PluginLaw subclass"),
])
def test_what_is_not_a_law_is_refused_in_one_line(name, problem):
    with pytest.raises(ValueError, match=problem):
        check_law(name)


def test_every_shipped_laws_gains_meet_the_plug_in_contract_and_round_trip_as_parameters():
    """The contract check_gains states is the one the built-in laws live by: each Gains passes
    it, and its defaults survive the controller node's ROS parameters and back."""
    from ppc_controller_node.laws import (LAWS, gain_overrides, gain_parameters, gains_class,
                                          make_gains)
    from ppc_controller_node.plugin import check_gains
    for name in (*LAWS, "ctc"):
        check_gains(gains_class(name), name)
        g = make_gains(name)
        assert make_gains(name, gain_overrides(name, gain_parameters(name, g))) == g, name


def test_plug_in_gains_are_checked_like_the_built_ins(user_module):
    g = make_gains("mylaws:Pd", {"kd": [1.0, 2.0, 3.0]})
    assert g.kd == (1.0, 2.0, 3.0) and g.kp == (900.0, 1600.0, 600.0)
    with pytest.raises(ValueError, match=r"gains\.mylaws:Pd\.kd"):
        make_gains("mylaws:Pd", {"kd": [1.0, 2.0]}, "gains.mylaws:Pd")
    with pytest.raises(ValueError, match="has no gains"):
        make_gains("test_plugins:Gainless", {"kp": 1.0})
    assert make_gains("test_plugins:Gainless", {}) is None
    # ros2 param set on a plug-in's gains: the same check, naming the parameter
    with pytest.raises(ValueError, match=r"mylaws:Pd\.kp"):
        gain_overrides("mylaws:Pd", {"mylaws:Pd.kp": [1.0], "mylaws:Pd.kd": [1.0, 2.0, 3.0]})


class Gainless(PluginLaw):
    def update(self, t_s, dt_s, q, qd, ref):
        return (0.0, 0.0, 0.0), {}



USER_KERNEL_LAW = '''
from dataclasses import dataclass
from typing import NamedTuple

from ppc_controller_node.base import KernelLaw, diag_tuple
from graph_common.compiling import jit

@dataclass(frozen=True)
class PdGains:
    kp: float = 900.0
    kd: float = 90.0

class K(NamedTuple):
    kp: float
    kd: float

class Extra(NamedTuple):
    samples: float

@jit
def pd_kernel(k, mem, t_s, dt_s, q, qd, ref):
    x, xd, _ = ref
    e = (x[0] - q[0], x[1] - q[1], x[2] - q[2])
    u = (k.kp * e[0] + k.kd * (xd[0] - qd[0]), k.kp * e[1] + k.kd * (xd[1] - qd[1]),
         k.kp * e[2] + k.kd * (xd[2] - qd[2]))
    e1 = (-e[0], -e[1], -e[2])
    return u, mem + 1.0, diag_tuple(e1, norm_e1=(e[0] ** 2 + e[1] ** 2 + e[2] ** 2) ** 0.5,
                                   saturated=False, extra=Extra(samples=mem))

class FastPd(KernelLaw):
    label = "FastPD"
    Gains = PdGains
    EXTRA = Extra._fields
    kernel = staticmethod(pd_kernel)

    def kernel_constants(self):
        return K(self.gains.kp, self.gains.kd)

    def initial_memory(self):
        return 0.0
'''


def test_a_users_own_kernel_is_compiled_in_process_with_the_samples_of_the_stepped_law(
        tmp_path, monkeypatch):
    """A plug-in KernelLaw: the in-process backend compiles the closed loop around the user's
    kernel; stepping it sample by sample (as the controller node does) gives the same bits."""
    (tmp_path / "fastlaws.py").write_text(USER_KERNEL_LAW)
    importable(monkeypatch, tmp_path)
    from puma_sim_node import plant
    from scenarios.backends.inprocess import simulate
    law = make_law("fastlaws:FastPd", {"kp": 1000.0})
    assert law.gains.kp == 1000.0 and label("fastlaws:FastPd") == "FastPD"
    compiled = simulate(law, plant.PlantConfig(), (0.0,) * 3, (0.0,) * 3, 5000.0, 1.0)
    stepped = simulate(law, plant.PlantConfig(), (0.0,) * 3, (0.0,) * 3, 5000.0, 1.0,
                       on_sample=lambda *a: None)         # the per-sample path of the node
    assert len(compiled.t) == len(stepped.t) == 5000
    for a, b in ((compiled.q, stepped.q), (compiled.qd, stepped.qd), (compiled.u, stepped.u)):
        assert a.tobytes() == b.tobytes()


def test_a_users_kernel_leaves_nothing_in_the_shared_cache_that_needs_its_module(tmp_path):
    """A user's kernel compiles the shared functions (the diagnostics) with its own types:
    a later process without the user's module, on the same kernel cache, still loads and runs
    every built-in law (a cache index naming the user's types could not be loaded there)."""
    import os
    import subprocess
    import sys
    (tmp_path / "laws").mkdir()
    (tmp_path / "laws" / "fastlaws.py").write_text(USER_KERNEL_LAW)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    run = ("from puma_sim_node import plant\n"
           "from ppc_controller_node.laws import make_law\n"
           "from scenarios.backends.inprocess import simulate\n"
           "for name in {names}:\n"
           "    r = simulate(make_law(name), plant.PlantConfig(), (0.0,) * 3, (0.0,) * 3, 1000.0,"
           " 0.05)\n"
           "    print(name, len(r.t))\n")
    user = subprocess.run([sys.executable, "-c", run.format(names=["fastlaws:FastPd"])],
                          env={**env, "PYTHONPATH": f"{tmp_path / 'laws'}:{env.get('PYTHONPATH', '')}"},
                          capture_output=True, text=True, timeout=600)
    assert user.returncode == 0, user.stderr
    later = subprocess.run([sys.executable, "-c", run.format(names=["pid"])],
                           env=env, capture_output=True, text=True, timeout=600)
    assert later.returncode == 0, later.stderr     # each law's loop calls the shared functions
    assert later.stdout.split() == ["pid", "50"]


def test_a_stand_in_has_the_gains_fields_types_and_defaults_of_the_law_itself():
    """The command knows a plug-in law through its probe: the stand-in's Gains is a dataclass
    of the same fields, types and defaults, so its gains are checked and recorded the same."""
    import dataclasses
    import typing
    from ppc_controller_node import probe
    from ppc_controller_node.probe_host import describe
    for tp in (float, int, bool, str, tuple[float, ...], tuple[float, float, float],
               tuple[float, float, float] | None, typing.Optional[tuple[float, ...]]):
        assert probe.type_of(probe.type_spec(tp)) == tp
    d = describe("ctc")                     # the shipped entry-point law, as a probe says it
    mirror = probe._mirror(json.loads(json.dumps(d["gains"])))
    real = type(make_gains("ctc"))
    assert [f.name for f in dataclasses.fields(mirror)] == [
        f.name for f in dataclasses.fields(real)]
    assert dataclasses.asdict(mirror()) == dataclasses.asdict(real())
    assert typing.get_type_hints(mirror) == typing.get_type_hints(real)


def test_a_stand_ins_gains_pickle_as_the_laws_own_gains_in_another_process():
    """A command sends a resolved scenario to worker processes (paper.py, sweeps): there its
    plug-in laws' gains are the law's own dataclass again, with the same values."""
    import pickle
    import subprocess
    import sys
    from ppc_controller_node.laws import probed
    with probed():
        stood_in = make_gains("ctc", {"kp": [1.0, 2.0, 3.0]})
        data = pickle.dumps(stood_in)
    assert type(stood_in).__module__ != "ppc_controller_node.ctc"     # the stand-in's
    out = subprocess.run([sys.executable, "-c", "import pickle, sys; g = pickle.loads("
                          "sys.stdin.buffer.read()); print(type(g).__module__, g.kp, g.kd)"],
                         input=data, capture_output=True, timeout=120, check=True)
    assert out.stdout.decode().split() == ["ppc_controller_node.ctc", "(1.0,", "2.0,", "3.0)",
                                           "(40.0,", "40.0,", "40.0)"]
