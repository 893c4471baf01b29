"""A hostile machine costs one line, never a traceback: an unusable or damaged kernel cache, a
full disk, no HOME, a closed terminal or stdout, Ctrl-C during the first compilation, files
that are not the project's recordings. Each case is a class; the runs are real commands."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import namedtuple
from pathlib import Path

import pytest

from graph_common import compiling
from scenarios import preflight, run
from test_bad_input import GOOD, _nothing_may_start, _refused  # noqa: F401 (the fixture)
from test_e2e import RUN

ROOT = Path(__file__).resolve().parents[1]

SHORT = "name: env\nduration_s: 0.2\ncontrol_rate_hz: 1000\ncontrollers: [pid]\n"


@pytest.mark.parametrize("kind", ["a regular file", "inside a regular file"])
def test_a_kernel_cache_folder_that_cannot_be_made_is_one_line(tmp_path, capsys, monkeypatch,
                                                                kind):
    a_file = tmp_path / "cache_file"
    a_file.write_text("not a folder")
    where = a_file if kind == "a regular file" else a_file / "below"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(where))
    monkeypatch.setattr(compiling.config, "CACHE_DIR", str(where / "digest"))
    f = tmp_path / "good.yaml"
    f.write_text(GOOD)
    line = _refused([str(f), "--out", str(tmp_path / "out")], capsys, tmp_path / "out")
    assert "NUMBA_CACHE_DIR" in line and "cannot be made" in line, line


@pytest.mark.parametrize("full", ["cache", "output"])
def test_a_full_disk_is_one_line_before_anything_is_made(tmp_path, capsys, monkeypatch, full):
    usage = namedtuple("usage", "total used free")
    real = shutil.disk_usage
    cache = Path(compiling.config.CACHE_DIR).resolve()

    def disk_usage(path):
        on_cache = Path(path).resolve() == cache
        if (full == "cache") == on_cache:
            return usage(10 ** 9, 10 ** 9 - 2 ** 20, 2 ** 20)     # 1 MiB free
        return real(path)
    monkeypatch.setattr(shutil, "disk_usage", disk_usage)
    f = tmp_path / "good.yaml"
    f.write_text(GOOD)
    line = _refused([str(f), "--out", str(tmp_path / "out")], capsys, tmp_path / "out")
    assert "1 MiB free" in line, line
    assert ("NUMBA_CACHE_DIR" in line) == (full == "cache"), line


def _shipped_runs() -> list[tuple[str, str]]:
    from scenarios.config import SCENARIO_DIR, load_scenario, resolve
    return [(f.name, c) for f in sorted(SCENARIO_DIR.glob("*.yaml"))
            for c in resolve(load_scenario(f), output_dir="unused").controllers]


@pytest.mark.parametrize("scenario", sorted({s for s, _ in _shipped_runs()}))
def test_the_disk_check_reserves_what_a_recording_takes(tmp_path, scenario):
    """Every law of every shipped scenario records at most BYTES_PER_SAMPLE a sample (the
    bytes 2 s more of the run add to its file: what a long run's file grows by), so the disk
    check before a run never reserves too little. A run that diverges early is judged by the
    samples it recorded."""
    from scenarios.backends.inprocess import record
    from scenarios.config import BYTES_PER_SAMPLE, SCENARIO_DIR, load_scenario, resolve
    s = load_scenario(SCENARIO_DIR / scenario)
    for name, controller in _shipped_runs():
        if name != scenario:
            continue
        sizes = []
        for seconds in (1.0, 3.0):
            r = resolve(s, controllers=[controller], duration_s=seconds, output_dir=str(tmp_path))
            path = tmp_path / f"{controller}_{seconds}.mcap"
            record(r, controller, path)
            counts = _samples(path)
            sizes.append((counts, path.stat().st_size))
        (n1, b1), (n2, b2) = sizes
        if n2 > n1:
            assert (b2 - b1) / (n2 - n1) <= BYTES_PER_SAMPLE, (scenario, controller,
                                                               (b2 - b1) / (n2 - n1))


def _samples(path: Path) -> int:
    """The /joint_states messages of a recording: its samples."""
    from graph_common import conventions as rc
    from graph_common.formats.mcap_reader import topic_counts
    return topic_counts(path)[rc.TOPIC_JOINT_STATES]


PD_LAW = """
from ppc_controller_node.plugin import PluginLaw

class Pd(PluginLaw):
    def update(self, t_s, dt_s, q, qd, ref):
        x, xd, _ = ref
        return tuple(900.0 * (x[i] - q[i]) + 90.0 * (xd[i] - qd[i]) for i in range(3)), {}
"""


def _scenario(tmp_path) -> Path:
    f = tmp_path / "env.yaml"
    f.write_text(SHORT)
    return f


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("limit, value, says", [("RLIMIT_FSIZE", 2 ** 20, "ulimit -f) is 1 MiB"),
                                                 ("RLIMIT_AS", 2 ** 20, "ulimit -v) is 1 MiB"),
                                                 ("RLIMIT_NOFILE", 20, "ulimit -n) is 20")])
def test_a_resource_limit_below_what_a_run_needs_is_one_line_before_anything_is_made(
        tmp_path, capsys, monkeypatch, limit, value, says):
    """A file size limit below a recording, an address-space limit below what the processes
    need (below it, OpenBLAS's start-up in scipy looped for ever), an open-files limit below
    what they need (EMFILE while a node imported its modules)."""
    import resource
    real = resource.getrlimit
    monkeypatch.setattr(resource, "getrlimit", lambda what: (
        (value, resource.RLIM_INFINITY) if what == getattr(resource, limit) else real(what)))
    f = tmp_path / "good.yaml"
    f.write_text(GOOD)
    line = _refused([str(f), "--out", str(tmp_path / "out")], capsys, tmp_path / "out")
    assert says in line and "raise it" in line, line


def _missing_cpu_feature() -> str | None:
    """A CPU feature numpy could dispatch to and this machine lacks (numpy refuses to be
    imported with it in NPY_ENABLE_CPU_FEATURES), or None."""
    import numpy as np
    return next(iter(np.show_config(mode="dicts")["SIMD Extensions"]["not found"]), None)


@pytest.mark.parametrize("command", ["run.py", "score.py", "sweep.py"])
@pytest.mark.parametrize("var, library", [("NUMBA_NUM_THREADS", "numba"),
                                          ("NPY_ENABLE_CPU_FEATURES", "numpy")])
def test_a_library_configuration_that_stops_its_import_is_one_line(procs, tmp_path, var,
                                                                   library, command):
    """numpy and numba read variables of their own when they are imported; a value that stops
    the import is refused by every command in one line naming the library and the variable,
    nothing made."""
    value = "0" if library == "numba" else _missing_cpu_feature()
    if value is None:
        pytest.skip("this machine has every CPU feature numpy dispatches to")
    out = tmp_path / "out"
    args = {"run.py": [str(_scenario(tmp_path)), "--out", str(out), "--no-plots"],
            "score.py": [str(tmp_path / "pid.mcap"), "--out", str(out)],
            "sweep.py": ["severity", "--out", str(out)]}[command]
    p = procs.start([sys.executable, str(ROOT / "scenarios" / command), *args],
                    env={**procs.env, var: value})
    stdout, err = p.communicate(timeout=120)
    assert p.returncode == 2 and stdout == "", stdout + err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"error: {library} cannot start (") and f"{var}={value}" in err, err
    assert not out.exists()


@pytest.mark.parametrize("backend", ["inprocess", "composed"])
def test_a_kernel_cache_that_cannot_take_a_compiled_kernel_is_one_line(procs, tmp_path, backend):
    """A file size limit (as a disk that fills during the first compilation) makes numba's save
    of a kernel fail: one line naming the cache, exit 2, no output folder left, never the
    damaged-entry loop. (run.py refuses such a limit before it compiles: that check is set
    aside here to reach the compilation.)"""
    f = _scenario(tmp_path)
    code = ("import sys; sys.path.insert(0, %r)\n"
            "from scenarios import preflight, run\n"
            "preflight.CHECKS = tuple(c for c in preflight.CHECKS if c.name != 'disk')\n"
            "sys.exit(run.main([%r, '--backend', %r, '--out', %r, '--no-plots']))\n"
            % (str(ROOT), str(f), backend, str(tmp_path / "out")))
    env = {**procs.env, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    p = procs.start(["bash", "-c", 'ulimit -f 64 && exec "$0" -c "$1"', sys.executable, code],
                    env=env)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 2, out + err
    assert "Traceback" not in out + err and "damaged entry" not in out, out + err
    (line,) = err.strip().splitlines()
    assert line.startswith("error: the kernel cache ") and "could not be saved" in line, line
    assert "ulimit -f" in line and "NUMBA_CACHE_DIR" in line, line
    assert not (tmp_path / "out").exists()


def test_a_damaged_kernel_cache_entry_is_compiled_again_with_a_note(procs, tmp_path):
    cache = tmp_path / "cache"
    env = {**procs.env, "NUMBA_CACHE_DIR": str(cache)}
    f = _scenario(tmp_path)
    first = procs.start(RUN + [str(f), "--backend", "inprocess", "--out", str(tmp_path / "a"),
                               "--no-plots"], env=env)
    assert first.wait(timeout=600) == 0
    entries = sorted(cache.rglob("*.nbi")) + sorted(cache.rglob("*.nbc"))
    assert entries
    for p in entries[::3]:                    # cut short, as a full disk or a crash leaves them
        p.write_bytes(p.read_bytes()[: max(1, p.stat().st_size // 2)])
    again = procs.start(RUN + [str(f), "--backend", "inprocess", "--out", str(tmp_path / "b"),
                               "--no-plots"], env=env)
    out, err = again.communicate(timeout=600)
    assert again.returncode == 0, out + err
    assert "Traceback" not in out + err
    assert "damaged entry" in out
    assert _summary(tmp_path / "b")["runs"][0]["status"] == "completed"


def test_a_run_without_home_completes(procs, tmp_path):
    """rcl puts its logs under $HOME: without one, a run's logs go to its output folder."""
    env = {k: v for k, v in procs.env.items() if k not in ("HOME", "ROS_HOME", "ROS_LOG_DIR")}
    p = procs.start(RUN + [str(_scenario(tmp_path)), "--backend", "composed", "--out",
                           str(tmp_path / "out"), "--no-plots"], env=env)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, out + err
    assert _summary(tmp_path / "out")["runs"][0]["status"] == "completed"


def test_a_closed_stdout_never_stops_a_run_or_loses_its_summary(procs, tmp_path):
    """``run.py … | head -1``: the reader goes away after its first line."""
    p = procs.start(RUN + [str(_scenario(tmp_path)), "--backend", "inprocess", "--out",
                           str(tmp_path / "out"), "--no-plots"])
    p.stdout.readline()
    p.stdout.close()                          # as head does
    err = p.stderr.read()
    assert p.wait(timeout=600) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err
    assert _summary(tmp_path / "out")["runs"][0]["status"] == "completed"


@pytest.mark.parametrize("redirect", [">/dev/full", ">&-", ">&- 2>&- <&-"])
def test_a_stdout_that_cannot_be_written_never_stops_a_run_or_spoils_its_files(procs, tmp_path,
                                                                            redirect):
    """stdout on a full disk, closed, or every standard stream closed (composed: the children
    inherit them): the run completes, its summary is written and its recording is valid (no
    file of the run takes a closed stream's number and a child's lines with it)."""
    from scenarios.analysis.scoring import score_file
    from graph_common.formats.mcap_reader import read_metadata
    from graph_common.formats.mcap_recover import is_closed
    out = tmp_path / "out"
    p = procs.start(["bash", "-c", f'exec "$@" {redirect}', "run", *RUN,
                     str(_scenario(tmp_path)), "--backend", "composed", "--out", str(out),
                     "--no-plots"])
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert "Traceback" not in err
    assert ("stdout cannot be written (No space left on device)" in err) == (
        redirect == ">/dev/full"), err
    assert _summary(out)["runs"][0]["status"] == "completed"
    assert is_closed(out / "pid.mcap") and read_metadata(out / "pid.mcap")["recording"]["complete"]
    assert score_file(out / "pid.mcap")["samples"] == 200


@pytest.mark.parametrize("setting, says", [
    ({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
     "RMW_IMPLEMENTATION=rmw_cyclonedds_cpp: this installation has rmw_fastrtps_cpp only"),
    ({"ROS_LOG_DIR": "{file}/logs"}, "ROS_LOG_DIR={file}/logs: rcl cannot make its log folder"),
    ({"ROS_LOG_DIR": "/proc/self/ros_logs"}, "ROS_LOG_DIR=/proc/self/ros_logs: rcl cannot make"),
    ({"ROS_HOME": "{file}"}, "ROS_HOME={file}: rcl cannot make its log folder {file}/log"),
    ({"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce"},
     "ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce: rcl cannot start a node under"),
    ({"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce",
      "ROS_SECURITY_KEYSTORE": "{file}"}, "SECURITY ERROR"),
    ({"ROS_DOMAIN_ID": "abc"}, "ROS_DOMAIN_ID=abc: not a ROS domain id (a whole number from 0"),
    ({"ROS_DOMAIN_ID": "233"}, "ROS_DOMAIN_ID=233: not a ROS domain id"),
    ({"ROS_DOMAIN_ID": "-1"}, "ROS_DOMAIN_ID=-1: not a ROS domain id"),
    ({"ROS_DOMAIN_ID": "4.5"}, "ROS_DOMAIN_ID=4.5: not a ROS domain id"),
])
def test_a_ros_environment_that_cannot_start_a_graph_is_one_line(procs, tmp_path, setting,
                                                                 says):
    """A graph backend refuses, before anything is made, what would stop rcl in every node:
    an RMW implementation that is not installed, a log folder that cannot be made, a security
    setup (SROS2 enforced) without a keystore for the nodes."""
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    setting = {var: value.format(file=a_file) for var, value in setting.items()}
    says = says.format(file=a_file)
    out = tmp_path / "out"
    p = procs.start(RUN + [str(_scenario(tmp_path)), "--backend", "composed", "--out",
                           str(out), "--no-plots"], env={**procs.env, **setting})
    stdout, err = p.communicate(timeout=120)
    assert p.returncode == 2 and stdout == "", stdout + err
    assert len(err.strip().splitlines()) == 1 and says in err, err
    assert not out.exists()


def test_every_node_process_is_confined_whatever_the_users_ros_environment(procs, tmp_path):
    """A user's ROS setup (static peers, a discovery server, Fast DDS profiles, the old
    localhost flag, a discovery range beyond the machine) never reaches a run's nodes: each has
    localhost discovery and none of what reaches past it; the domain the user exported is
    the run's (it is free)."""
    from scenarios.backends._domain import BEYOND_LOCALHOST
    from test_e2e import _descendants
    f = tmp_path / "slow.yaml"
    f.write_text("name: confined\nduration_s: 30\ncontrollers: [pid]\n")
    user = {"ROS_STATIC_PEERS": "192.0.2.1", "ROS_DISCOVERY_SERVER": "192.0.2.1:11811",
            "ROS_SUPER_CLIENT": "1", "FASTRTPS_DEFAULT_PROFILES_FILE": str(f),
            "FASTDDS_DEFAULT_PROFILES_FILE": str(f), "ROS_LOCALHOST_ONLY": "0",
            "ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert set(user) >= set(BEYOND_LOCALHOST)
    p = procs.start(RUN + [str(f), "--backend", "processes", "--out", str(tmp_path / "out"),
                           "--no-plots", "--rtf", "1"], env={**procs.env, **user})
    _wait_for(tmp_path / "out" / "pid.mcap", p)
    envs = []
    for pid in _descendants(p.pid):
        try:
            raw = Path(f"/proc/{pid}/environ").read_bytes()
        except OSError:
            continue
        envs.append(dict(kv.split("=", 1) for kv in raw.decode(errors="replace").split("\0")
                         if "=" in kv))
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    nodes = [e for e in envs if "ROS_DOMAIN_ID" in e]
    assert len(nodes) >= 3, envs                   # plant with recorder, controller, injector
    for e in nodes:
        assert e["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert e["ROS_DOMAIN_ID"] == "7"
        assert not set(e) & set(BEYOND_LOCALHOST), set(e) & set(BEYOND_LOCALHOST)


@pytest.mark.parametrize("how", ["exported", "flag"])
def test_a_domain_another_run_holds_is_refused_in_one_line(procs, tmp_path, how):
    """The domain a user chose (ROS_DOMAIN_ID, --domain) while another run of the machine holds
    it: one line naming it and the holder, exit 2, nothing made."""
    from scenarios.backends._domain import hold_domain
    with hold_domain(8) as held:
        env = {**procs.env, "ROS_DOMAIN_ID": "8"} if how == "exported" else procs.env
        flags = ["--domain", "8"] if how == "flag" else []
        out = tmp_path / "out"
        p = procs.start(RUN + [str(_scenario(tmp_path)), "--out", str(out), *flags], env=env)
        stdout, err = p.communicate(timeout=120)
        assert held.domain_id == 8
    assert p.returncode == 2 and stdout == "", stdout + err
    what = "ROS_DOMAIN_ID=8" if how == "exported" else "--domain 8"
    assert err.strip().splitlines() == [
        f"error: {what}: another run on this machine holds ROS domain 8 (pid {os.getpid()}); "
        "choose another, or unset ROS_DOMAIN_ID to be given a free one"], err
    assert not out.exists()


def test_the_domain_flag_puts_the_graph_on_that_domain(procs, tmp_path):
    """``--domain N`` (over an exported ROS_DOMAIN_ID): every node of the run is on N, the one
    run at a time there, and the run says so."""
    from test_e2e import _descendants
    f = tmp_path / "slow.yaml"
    f.write_text("name: mine\nduration_s: 30\ncontrollers: [pid, ppc]\n")
    p = procs.start(RUN + [str(f), "--backend", "processes", "--out", str(tmp_path / "out"),
                           "--no-plots", "--rtf", "1", "--domain", "9"],
                    env={**procs.env, "ROS_DOMAIN_ID": "10"})
    _wait_for(tmp_path / "out" / "ppc.mcap", p)          # the paper's law runs first
    domains = set()
    for pid in _descendants(p.pid):
        try:
            raw = Path(f"/proc/{pid}/environ").read_bytes()
        except OSError:
            continue
        env = dict(kv.split("=", 1) for kv in raw.decode(errors="replace").split("\0")
                   if "=" in kv)
        if "ROS_DOMAIN_ID" in env:               # a node's process (not a probe of run.py)
            domains.add(env["ROS_DOMAIN_ID"])
    p.send_signal(signal.SIGINT)
    stdout, _ = p.communicate(timeout=120)
    assert domains == {"9"}, domains             # the plant's, the controller's, the injector's
    assert "ROS graph on ROS_DOMAIN_ID=9 (as --domain 9 asks)" in stdout, stdout
    assert "2 run(s) of 30 s at 5000 Hz, 1 at a time" in stdout, stdout


def test_a_current_folder_that_was_removed_is_one_line(procs, tmp_path):
    gone = tmp_path / "gone"
    gone.mkdir()
    p = procs.start(["bash", "-c", 'cd "$1" && rmdir "$1" && shift && exec "$@"', "run",
                     str(gone), *RUN, str(_scenario(tmp_path)), "--out",
                     str(tmp_path / "out")])
    out, err = p.communicate(timeout=120)
    assert p.returncode == 2 and out == "", out + err
    assert len(err.strip().splitlines()) == 1 and "the current folder" in err, err
    assert not (tmp_path / "out").exists()


def _wait_for(path: Path, p: subprocess.Popen, timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
        time.sleep(0.05)


def test_a_closed_terminal_stops_the_run_as_sigterm_does(procs, tmp_path):
    """SIGHUP: every node stopped, summary.json written with the runs' true status."""
    f = tmp_path / "long.yaml"
    f.write_text("name: hup\nduration_s: 60\ncontrollers: [pid]\n")
    p = procs.start(RUN + [str(f), "--backend", "composed", "--out", str(tmp_path / "out"),
                           "--no-plots", "--rtf", "1"])
    _wait_for(tmp_path / "out" / "pid.mcap", p)
    time.sleep(1.0)
    p.send_signal(signal.SIGHUP)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, out + err
    assert "Traceback" not in out + err
    (r,) = _summary(tmp_path / "out")["runs"]
    assert r["status"] == "interrupted"


@pytest.mark.parametrize("after_s", [0.0, 0.7, 2.0])
def test_ctrl_c_during_the_first_compilation_is_one_line(procs, tmp_path, after_s):
    """At any moment of the first compilation (which takes seconds: numba inside LLVM, whose
    callbacks would drop a KeyboardInterrupt raised there), Ctrl-C stops the command."""
    env = {**procs.env, "NUMBA_CACHE_DIR": str(tmp_path / "empty_cache")}
    p = procs.start(RUN + [str(_scenario(tmp_path)), "--backend", "inprocess", "--out",
                           str(tmp_path / "out"), "--no-plots"], env=env)
    deadline = time.monotonic() + 120
    while "compiling the kernels" not in (line := p.stdout.readline()):
        assert line and time.monotonic() < deadline, p.communicate()
    time.sleep(after_s)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, out + err
    assert "Traceback" not in out + err and "Exception ignored" not in err, err
    assert "started" not in out, out                     # no run began after it


@pytest.mark.parametrize("what, says", [("folder", "a folder"), ("missing", "no such file"),
                                        ("fifo", "a named pipe (FIFO)")])
def test_score_py_names_a_path_that_is_not_a_file(tmp_path, what, says):
    """What is not a regular file (a folder, a FIFO that would block the reader for ever, a
    path that does not exist) is named as such in one line, before anything is read."""
    f = tmp_path / "thing.mcap"
    if what == "folder":
        f.mkdir()
    elif what == "fifo":
        os.mkfifo(f)
    score = [sys.executable, str(Path(run.__file__).parent / "score.py"), str(f),
             "--out", str(tmp_path / "scored"), "--no-plots"]
    p = subprocess.run(score, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stdout == "", p.stdout + p.stderr
    assert p.stderr == f"error: {f}: {says}: name the recordings (.mcap files) to score\n"
    assert not (tmp_path / "scored").exists()


@pytest.mark.parametrize("what", ["png", "empty", "other_tool"])
def test_score_py_names_what_is_not_one_of_its_recordings(tmp_path, what):
    f = tmp_path / f"thing.{'png' if what == 'png' else 'mcap'}"
    if what == "png":
        f.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(200))
    elif what == "empty":
        f.write_bytes(b"")
    else:                                     # a valid MCAP with a JointState of 2 joints
        from mcap_ros2.writer import Writer
        with open(f, "wb") as fh:
            w = Writer(fh)
            schema = w.register_msgdef("sensor_msgs/msg/JointState", (
                "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
                "float64[] velocity\nfloat64[] effort\n================================"
                "================================================\nMSG: std_msgs/Header\n"
                "builtin_interfaces/Time stamp\nstring frame_id\n"))
            for k in range(10):
                w.write_message("/joint_states", schema, {
                    "header": {"stamp": {"sec": 0, "nanosec": k}, "frame_id": ""},
                    "name": ["a", "b"], "position": [0.0, 1.0], "velocity": [], "effort": []},
                    log_time=k, publish_time=k)
            w.finish()
    score = [sys.executable, str(Path(run.__file__).parent / "score.py"), str(f),
             "--out", str(tmp_path / "scored"), "--no-plots"]
    p = subprocess.run(score, capture_output=True, text=True, timeout=120)
    assert "Traceback" not in p.stdout + p.stderr
    if what == "other_tool":              # scored as nothing: said, and the exit says so
        assert p.returncode == 1, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and "not scored" in lines[0] and str(f) in lines[0], lines
        (r,) = json.loads((tmp_path / "scored" / "summary.json").read_text())["runs"]
        assert "rms_rad" not in r and "not a recording" in r["message"], r
    else:
        assert p.returncode == 2 and "not an MCAP file" in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("backend", ["inprocess", "composed", "processes"])
def test_a_disk_that_fills_during_a_run_is_named_as_such(procs, tmp_path, backend):
    """The recording written to /dev/full (every write: no space left): the run fails naming
    the recorder and the full disk, summary.json says so, no traceback in any log."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "pid.mcap").symlink_to("/dev/full")       # not a recording: replaced when told
    p = procs.start(RUN + [str(_scenario(tmp_path)), "--backend", backend, "--out", str(out),
                           "--no-plots", "--overwrite"])
    stdout, stderr = p.communicate(timeout=600)
    assert p.returncode == 1, stdout + stderr
    (r,) = _summary(out)["runs"]
    assert r["status"] == "failed"
    assert "node recorder failed (disk_full)" in r["message"] and "disk" in r["message"]
    logs = "".join(f.read_text() for f in (out / "logs").rglob("*.log"))
    assert "Traceback" not in logs + stdout + stderr


@pytest.mark.parametrize("where", ["a full disk", "a file size limit"])
def test_the_standalone_recorder_without_room_for_its_file_is_one_line(procs, tmp_path, where):
    """``python -m scenarios.recording.recorder`` (for a graph started some other way) with
    its file on a full disk, or under a file size limit (``ulimit -f``) smaller than its
    header: one line naming the file and the cause, exit 7."""
    output = "/dev/full" if where == "a full disk" else str(tmp_path / "r.mcap")
    cmd = [sys.executable, "-m", "scenarios.recording.recorder", "--output", output,
           "--samples", "10"]
    if where == "a file size limit":
        cmd = ["bash", "-c", 'ulimit -f 4 && exec "$@"', "bash", *cmd]
    p = procs.start(cmd, cwd=ROOT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 7, out + err
    cause = ("the disk filled up (No space left on device)" if where == "a full disk" else
             "reached the file size limit of its process (ulimit -f) (File too large)")
    assert err.strip() == (f"recorder: {output}: {cause}; the recording holds what was "
                           f"written before"), err


@pytest.mark.parametrize("backend", ["inprocess", "composed", "processes"])
def test_a_run_from_another_folder_with_relative_paths_writes_where_it_was_told(procs, tmp_path,
                                                                              backend):
    """Started in a folder of its own (spaces and unicode in its name) with the scenario,
    ``--out``, a plug-in law's PYTHONPATH and rcl's ROS_LOG_DIR relative to it, under
    ``LANG=C``, with ``TMPDIR`` naming no folder: the runs complete and every file lands in
    that folder, none in the project's. A ``scenarios/`` folder of the user's there shadows
    none of the project's modules."""
    here = tmp_path / "a wörk dir"
    (here / "my laws").mkdir(parents=True)
    (here / "my laws" / "mylaw.py").write_text(PD_LAW)
    (here / "scenarios").mkdir()                       # a user's own, beside the command
    (here / "scenarios" / "__init__.py").write_text("raise ImportError('the user\'s own')\n")
    (here / "env.yaml").write_text(SHORT)
    before = set(ROOT.iterdir())
    env = {**procs.env, "LANG": "C", "LC_ALL": "C", "TMPDIR": str(tmp_path / "gone"),
           "PYTHONPATH": "my laws", "ROS_LOG_DIR": "ros logs"}
    p = procs.start(RUN + ["env.yaml", "--backend", backend, "--out", "out ü/run", "--no-plots",
                           "--controllers", "pid,mylaw:Pd"], env=env, cwd=here)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, out + err
    run_dir = here / "out ü" / "run"
    assert [r["status"] for r in _summary(run_dir)["runs"]] == ["completed", "completed"]
    assert (run_dir / "pid.mcap").is_file() and (run_dir / "logs" / "pid").is_dir()
    assert (run_dir / "mylaw.Pd.mcap").is_file()
    assert (here / "ros logs").is_dir() == (backend != "inprocess")
    assert set(ROOT.iterdir()) == before


def test_the_default_output_folder_is_under_the_folder_the_run_was_started_in(procs, tmp_path):
    (tmp_path / "env.yaml").write_text(SHORT)
    p = procs.start(RUN + ["env.yaml", "--backend", "processes", "--no-plots"], cwd=tmp_path)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, out + err
    assert _summary(tmp_path / "runs" / "env")["runs"][0]["status"] == "completed"


@pytest.mark.parametrize("backend", ["inprocess", "composed", "processes"])
@pytest.mark.parametrize("setting", [{"PYTHONWARNINGS": "error,ignore::DeprecationWarning"},
                                     {"PYTHONOPTIMIZE": "2"}], ids=["warnings", "optimize"])
def test_a_run_under_strict_warnings_or_without_docstrings_is_clean(procs, tmp_path, backend,
                                                                    setting):
    """Every warning of the project's own code an error (files left open included), or
    ``python -OO`` (no docstrings, no asserts): the run completes as it does otherwise and no
    log holds a traceback or a warning."""
    out = tmp_path / "out"
    p = procs.start(RUN + [str(_scenario(tmp_path)), "--backend", backend, "--out", str(out),
                           "--no-plots"], env={**procs.env, **setting})
    stdout, stderr = p.communicate(timeout=600)
    assert p.returncode == 0, stdout + stderr
    assert _summary(out)["runs"][0]["status"] == "completed"
    logs = "".join(f.read_text() for f in (out / "logs").rglob("*.log"))
    assert "Traceback" not in logs + stdout + stderr and "Warning" not in logs + stderr, logs


@pytest.mark.parametrize("backend", ["composed", "processes"])
def test_warning_filters_the_ros_wheels_cannot_import_under_are_one_line(
        tmp_path, capsys, monkeypatch, _nothing_may_start, backend):
    """``PYTHONWARNINGS=error``: a module the ROS 2 wheels import warns (lark's use of
    sre_parse), so no node's process could start; the in-process backend starts none."""
    monkeypatch.setenv("PYTHONWARNINGS", "error")
    f = tmp_path / "good.yaml"
    f.write_text(GOOD)
    line = _refused([str(f), "--backend", backend, "--out", str(tmp_path / "out")], capsys,
                    tmp_path / "out")
    assert line.startswith("error: PYTHONWARNINGS=error: the ROS 2 wheels' own imports fail")
    assert "DeprecationWarning" in line and "--backend inprocess" in line, line
    assert preflight.ros_problem("inprocess") is None
    monkeypatch.setenv("PYTHONWARNINGS", "error,ignore::DeprecationWarning")
    assert preflight.ros_problem(backend) is None
