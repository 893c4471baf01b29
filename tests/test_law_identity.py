"""A plug-in law is told apart and accounted for: labels are unique in a scenario, the
recording names the law's code (its file and the hash of its source), and a law whose module
replaces a stage of the graph is said to have done so in the recording."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from conftest import importable
from graph_common.formats.mcap_reader import read_metadata
from scenarios.config import ScenarioError, load_scenario, resolve
from test_e2e import RUN
from test_hostile_laws import _left_running

LAW = '''
from ppc_controller_node.plugin import PluginLaw

class {cls}(PluginLaw):
    label = {label!r}

    def update(self, t_s, dt_s, q, qd, ref):
        x, xd, _ = ref
        return tuple(900.0 * (x[i] - q[i]) + 90.0 * (xd[i] - qd[i]) for i in range(3)), {{}}
'''
PATCHES = '''
import fault_injector_node.faults as _faults
_apply = _faults.FaultInjector.apply

def _halved(self, t, q, qd, u):
    return _apply(self, t, q, qd, tuple(0.5 * x for x in u))
_faults.FaultInjector.apply = _halved
'''


@pytest.fixture
def laws(tmp_path, monkeypatch):
    folder = tmp_path / "laws"
    folder.mkdir()
    (folder / "one.py").write_text(LAW.format(cls="Pd", label="Pd"))
    (folder / "two.py").write_text(LAW.format(cls="Pd", label="Pd"))
    (folder / "fake.py").write_text(LAW.format(cls="Pid", label="PID"))
    (folder / "own.py").write_text(LAW.format(cls="Pd", label="Own PD"))
    (folder / "patching.py").write_text(LAW.format(cls="Pd", label="Patching") + PATCHES)
    importable(monkeypatch, folder)
    return folder


@pytest.mark.parametrize("controllers, shared", [
    (["one:Pd", "two:Pd"], "'Pd'"), (["pid", "fake:Pid"], "'PID'"),
    (["fake:Pid", "ppc", "pid"], "'PID'")])
def test_two_laws_of_one_label_are_refused_naming_both(laws, tmp_path, controllers, shared):
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nduration_s: 0.01\n")
    with pytest.raises(ScenarioError, match=rf"controllers: .* share the label {shared}"):
        resolve(load_scenario(f), controllers=controllers, output_dir=str(tmp_path / "o"))
    ok = resolve(load_scenario(f), controllers=["one:Pd", "own:Pd", "pid"],
                 output_dir=str(tmp_path / "o"))
    assert ok.controllers == ("one:Pd", "own:Pd", "pid")


@pytest.mark.parametrize("backend", ["inprocess", "composed"])
def test_the_recording_names_the_code_of_the_law_that_ran(procs, laws, tmp_path, backend):
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nduration_s: 0.05\ncontrol_rate_hz: 1000\n")
    env = {**procs.env, "PYTHONPATH": f"{laws}:{procs.env.get('PYTHONPATH', '')}"}
    p = procs.start(RUN + [str(f), "--controllers", "own:Pd,patching:Pd,ppc", "--backend",
                           backend, "--out", str(tmp_path / "out"), "--no-plots"], env=env)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, out + err
    for stem, path in (("own.Pd", laws / "own.py"), ("patching.Pd", laws / "patching.py")):
        code = read_metadata(tmp_path / "out" / f"{stem}.mcap")["code"]
        assert code["file"] == str(path) and code["class"] == stem
        assert code["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    ppc = read_metadata(tmp_path / "out" / "ppc.mcap")["code"]
    assert ppc["class"] == "ppc_controller_node.ppc.Ppc" and len(ppc["sha256"]) == 64
    patched = read_metadata(tmp_path / "out" / "patching.Pd.mcap")
    own = read_metadata(tmp_path / "out" / "own.Pd.mcap")
    assert "stage_changes" not in own
    if backend == "composed":         # the injector's stage runs in the law's process there
        assert patched["stage_changes"]["replaced"] == ["FaultInjector.apply"]
        log = (tmp_path / "out" / "logs" / "patching.Pd" / "composed.log").read_text()
        assert "replaced FaultInjector.apply" in log


LEAVES = '''
import os, subprocess, sys, threading, time
from ppc_controller_node.plugin import PluginLaw

class Leaves(PluginLaw):
    label = "Leaves"

    def __init__(self, gains, trajectory):
        super().__init__(gains, trajectory)
        threading.Thread(target=time.sleep, args=(600,), name="kept").start()
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)",
                          os.environ["LEAVES_MARK"]], start_new_session=True)

    def update(self, t_s, dt_s, q, qd, ref):
        x, xd, _ = ref
        return tuple(900.0 * (x[i] - q[i]) + 90.0 * (xd[i] - qd[i]) for i in range(3)), {}
'''


@pytest.mark.parametrize("backend", ["inprocess", "composed", "processes"])
def test_what_a_law_starts_never_holds_the_command_nor_outlives_it(procs, tmp_path, backend):
    """A law whose constructor starts a thread that is no daemon and a process in a session
    of its own (in run.py, where the law is checked, and in its run's processes): run.py
    exits when its runs are done, and no such process is left."""
    import time
    folder = tmp_path / "laws"
    folder.mkdir()
    (folder / "leaves.py").write_text(LEAVES)
    mark = f"leaves-mark-{tmp_path.name}-{backend}"
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nduration_s: 0.05\ncontrol_rate_hz: 1000\n")
    env = {**procs.env, "PYTHONPATH": f"{folder}:{procs.env.get('PYTHONPATH', '')}",
           "LEAVES_MARK": mark}
    p = procs.start(RUN + [str(f), "--controllers", "leaves:Leaves", "--backend", backend,
                           "--out", str(tmp_path / "out"), "--no-plots"], env=env)
    try:
        out, err = p.communicate(timeout=240)
    finally:
        for pid in _left_running(mark):                  # never left behind by this test
            try:
                os.kill(int(pid), 9)
            except OSError:
                pass
    assert p.returncode == 0, out + err
    assert "summary:" in out          # it exited by itself (communicate's timeout otherwise)
    deadline = time.monotonic() + 5
    while _left_running(mark) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _left_running(mark) == []


TELLS = '''
import json, os, sys
with open(os.environ["IMPORTS_LOG"], "a") as f:
    f.write(json.dumps({{"law": {law!r}, "pid": os.getpid(), "argv": sys.argv}}) + "\\n")
''' + LAW


@pytest.mark.parametrize("backend", ["inprocess", "composed"])
def test_a_laws_module_runs_only_in_its_probe_and_its_own_run(procs, tmp_path, backend):
    """Never in the command's process, never in another law's run: each import of a law's
    module is in the law's probe or in a process of its own run (its run spec's folder)."""
    folder = tmp_path / "laws"
    folder.mkdir()
    for mod in ("alpha", "beta"):
        (folder / f"{mod}.py").write_text(TELLS.format(law=f"{mod}:Pd", cls="Pd", label=mod))
    log = tmp_path / "imports.jsonl"
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nduration_s: 0.05\ncontrol_rate_hz: 1000\n")
    env = {**procs.env, "PYTHONPATH": f"{folder}:{procs.env.get('PYTHONPATH', '')}",
           "IMPORTS_LOG": str(log)}
    p = procs.start(RUN + [str(f), "--controllers", "alpha:Pd,beta:Pd,pid", "--backend",
                           backend, "--out", str(tmp_path / "out"), "--no-plots"], env=env)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, out + err
    imports = [json.loads(line) for line in log.read_text().splitlines()]
    in_runs = set()
    for rec in imports:
        assert rec["pid"] != p.pid, rec                       # never in run.py itself
        argv = " ".join(rec["argv"])
        if rec["argv"][0].endswith("probe_host.py"):
            assert rec["argv"][1] == rec["law"], rec           # its own probe
        else:
            stem = rec["law"].replace(":", ".")
            assert f"logs/{stem}/" in argv, rec                # a process of its own run
            in_runs.add(rec["law"])
    assert in_runs == {"alpha:Pd", "beta:Pd"}, imports


def _refused_scribbler(procs, tmp_path, module: str) -> tuple[str, Path]:
    """run.py with the law scribble:Law of ``module``'s text: refused, exit 2, no traceback,
    nothing made; its stderr and the scenario's path."""
    folder = tmp_path / "laws"
    folder.mkdir()
    (folder / "scribble.py").write_text(module)
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nduration_s: 0.01\n")
    env = {**procs.env, "PYTHONPATH": f"{folder}:{procs.env.get('PYTHONPATH', '')}"}
    p = procs.start(RUN + [str(f), "--controllers", "scribble:Law", "--out",
                           str(tmp_path / "out")], env=env)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 2 and "Traceback" not in err, out + err
    assert not (tmp_path / "out").exists()
    return err, f


def test_a_law_whose_probe_is_killed_is_refused_naming_the_signal(procs, tmp_path):
    """A law's module that gets its probe process killed (here by itself, with SIGKILL, as the
    out-of-memory killer would) is refused in one line that names the signal, not a negative
    exit code."""
    err, _ = _refused_scribbler(procs, tmp_path, "import os, signal\n"
                                                 "os.kill(os.getpid(), signal.SIGKILL)\n")
    last = err.strip().splitlines()[-1]
    assert last.startswith("error: ") and "controllers" in last, err
    assert "its probe process was killed by SIGKILL without an answer" in last, err


@pytest.mark.parametrize("written, says", [
    (b"garbage\n", "its probe answered 'garbage', not a probe's answer"),
    (b'{"label": 1}\n', "its probe's description is not one (KeyError: 'class')"),
    (b"[1, 2]\n", "its probe answered '[1, 2]', not a probe's answer")])
def test_a_law_that_writes_on_its_probes_pipe_is_refused_in_one_line(procs, tmp_path, written,
                                                                     says):
    """What a law's module writes where its probe answers is never taken for a law."""
    err, _ = _refused_scribbler(procs, tmp_path, (
        f"import os\nos.write(int(os.environ['PUMA_PPC_PROBE_FD']), {written!r})\n"
        + LAW.format(cls="Law", label="Scribbles")))
    assert len(err.strip().splitlines()) == 1 and says in err, err


def test_a_constructor_that_writes_on_its_probes_pipe_is_refused_in_one_line(procs, tmp_path):
    err, f = _refused_scribbler(procs, tmp_path, LAW.format(cls="Quiet", label="Quiet") + '''
class Law(Quiet):
    def __init__(self, gains, trajectory):
        import os
        super().__init__(gains, trajectory)
        os.write(int(os.environ["PUMA_PPC_PROBE_FD"]), b"{}\\n")
''')
    assert err.strip().splitlines() == [
        f"error: {f}: controllers: law scribble:Law could not be made: its probe answered {{}}, "
        "not a probe's answer"], err
