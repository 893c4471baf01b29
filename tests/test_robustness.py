"""First contact: the kernel cache owns only itself, recordings survive a killed writer, a failing
node is named at once, and one output folder holds one run."""
from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from graph_common import compiling
from graph_common.conventions import STOP_FAILED
from graph_common.formats import cdr
from graph_common import ros_common as rc
from scenarios.backends._domain import FolderBusy, lock_folder
from graph_common.formats.mcap_recover import is_closed, recover
from scenarios.recording.mcap_io import McapSink
from graph_common.formats.mcap_reader import read_metadata, topic_counts
from test_e2e import _alive, _cmdline, _descendants

ROOT = Path(__file__).resolve().parents[1]
RUN = [sys.executable, str(ROOT / "scenarios/run.py")]
WEEK_AGO = time.time() - 8 * 86400


# ----------------------------------------------------------------------------- kernel cache
def _old_folder(path: Path, marked: bool) -> Path:
    path.mkdir(parents=True)
    (path / "keep.txt").write_text("not the project's")
    if marked:
        (path / compiling.MARKER).write_text("")
        os.utime(path / compiling.MARKER, (WEEK_AGO, WEEK_AGO))
    os.utime(path, (WEEK_AGO, WEEK_AGO))
    return path


def test_importing_the_kernels_deletes_nothing_beside_a_user_cache(tmp_path):
    """The reported case: NUMBA_CACHE_DIR=/x/shared with an unrelated 10-day-old folder in it."""
    shared = tmp_path / "shared"
    stranger = _old_folder(shared / "someone_elses", marked=False)
    code = ("import graph_common.compiling as j, ppc_controller_node.ppc, scenarios.backends._loop; "
            "print(j.prepare_cache())")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(shared)}
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=True).stdout
    assert out.strip() == "[]" and (stranger / "keep.txt").is_file()


def test_pruning_removes_only_the_projects_own_stale_folders(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = tmp_path / ".numba_cache"
    monkeypatch.setattr(compiling, "_default_root", lambda *_: root)
    ours_old = _old_folder(root / "0000000000000000", marked=True)
    stranger = _old_folder(root / "not_ours", marked=False)
    current = root / "1111111111111111"
    removed = compiling.prepare_cache(current)
    assert removed == [ours_old] and not ours_old.exists()
    assert (stranger / "keep.txt").is_file() and (current / compiling.MARKER).is_file()
    # a recent folder of ours stays
    recent = root / "2222222222222222"
    recent.mkdir()
    (recent / compiling.MARKER).write_text("")
    assert compiling.prepare_cache(current) == [] and recent.is_dir()


def test_under_a_user_cache_dir_nothing_is_pruned(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    ours_old = _old_folder(tmp_path / "0000000000000000", marked=True)
    assert compiling.prepare_cache(tmp_path / "1111111111111111") == [] and ours_old.is_dir()


def test_a_second_process_loads_every_kernel_and_closed_loop_from_the_cache(tmp_path):
    """Warm start: nothing compiled, the in-process closed loops included (they used to be
    compiled in every process)."""
    code = ("import sys; sys.path.insert(0, %r)\n"
            "from scenarios.config import find_scenario, load_scenario, resolve\n"
            "from scenarios.backends._warm import warm_up\n"
            "r = resolve(load_scenario(find_scenario('fault')), controllers=['pid', 'ppc'])\n"
            "print(warm_up(r, r.controllers, loops=True).compiled)\n" % str(ROOT))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    counts = [int(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, timeout=600, check=True).stdout.split()[-1])
              for _ in range(2)]
    assert counts[0] > 0 and counts[1] == 0, counts


@pytest.mark.parametrize("loops", [False, True])
def test_a_first_run_compiles_in_two_processes_and_the_next_loads_everything(tmp_path, loops):
    """An empty cache: half the units (by their cost) compile in a child forked beside this
    process (``_warm.compile_beside``), and everything is in the cache afterwards: a second
    process compiles nothing (and starts no helper)."""
    code = ("import json, sys; sys.path.insert(0, %r)\n"
            "from scenarios.config import find_scenario, load_scenario, resolve\n"
            "from scenarios.backends._warm import compile_beside, warm_up\n"
            "r = resolve(load_scenario(find_scenario('fault')), controllers=['pid', 'ppc'])\n"
            "got = []\n"
            "def helper(units):\n"
            "    wait = compile_beside(r, units, %r)\n"
            "    return lambda: got.append((units, wait())) or got[-1][1]\n"
            "w = warm_up(r, r.controllers, loops=%r, helper=helper)\n"
            "print(json.dumps({'compiled': w.compiled, 'helper': got}))\n"
            % (str(ROOT), loops, loops))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    first, second = [json.loads(subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600,
        check=True).stdout.splitlines()[-1]) for _ in range(2)]
    ((units, helped),) = first["helper"]
    assert units and helped > 0 and first["compiled"] > helped, first
    assert second == {"compiled": 0, "helper": []}, second


def test_the_forked_helper_dies_with_its_command_and_is_not_forked_beside_other_threads(
        procs, tmp_path):
    """A command killed (SIGKILL) while its forked helper compiles leaves no helper behind;
    and a process that runs a thread of its own forks none (the helper's wait gives None: the
    units are compiled in the process itself)."""
    code = ("import sys, time; sys.path.insert(0, %r)\n"
            "from scenarios.config import find_scenario, load_scenario, resolve\n"
            "from scenarios.backends._warm import compile_beside\n"
            "r = resolve(load_scenario(find_scenario('fault')), controllers=['ppc'])\n"
            "wait = compile_beside(r, ['ppc', 'plant', 'faults'], True)\n"
            "print('forked', flush=True)\n"
            "time.sleep(120)\n" % str(ROOT))
    p = procs.start([sys.executable, "-c", code],
                    env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    assert p.stdout.readline().strip() == "forked", p.stderr.read()
    helpers = _descendants(p.pid)
    assert len(helpers) == 1 and _alive(helpers), helpers        # compiling (many seconds)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=10)
    deadline = time.monotonic() + 10
    while _alive(helpers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(helpers), helpers

    threaded = ("import os, sys, threading; sys.path.insert(0, %r)\n"
                "from scenarios.config import find_scenario, load_scenario, resolve\n"
                "from scenarios.backends._warm import compile_beside\n"
                "r = resolve(load_scenario(find_scenario('fault')), controllers=['pid'])\n"
                "release = threading.Event()\n"
                "other = threading.Thread(target=release.wait)\n"
                "other.start()\n"
                "wait = compile_beside(r, ['pid'], False)\n"
                "print(open('/proc/self/task/%%d/children' %% os.getpid()).read().split(), "
                "wait())\n"
                "release.set()\n" % str(ROOT))
    out = subprocess.run([sys.executable, "-c", threaded], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "c2")})
    assert out.stdout.split("\n")[0] == "[] None", (out.stdout, out.stderr)


def test_the_units_are_shared_by_cost_and_each_compiled_once():
    """Each unit goes to one side; the sides' costs, the helper's start-up counted on its
    side, differ by at most the dearest unit; two laws of one kernel (KIN) go to one side,
    where the second costs nothing more."""
    from scenarios.backends._warm import COST, HELPER_START, KIN, share
    names = ["plant", "faults", "sensors", "pid", "smpid", "logblf", "tanblf", "ppc", "ctc"]
    a, b = share(names)
    assert sorted(a + b) == sorted(names)
    for n, kin in KIN.items():
        assert (n in a) == (kin in a), (a, b)
    cost = [sum(COST.get(n, 1.0) for n in side if KIN.get(n) not in side) for side in (a, b)]
    assert abs(cost[0] - cost[1] - HELPER_START) <= max(COST.values()), (a, b, cost)
    assert share(["plant"]) == (["plant"], [])
    assert sorted(sum(share(["tanblf", "ppc"]), [])) == ["ppc", "tanblf"]   # alone, it counts


# ----------------------------------------------------------------------------- recovery
def _recording(path: Path, samples: int) -> None:
    """``samples`` samples of /clock and /joint_states, in chunks of 64 KiB (about 400 samples
    each: many chunks in a small file)."""
    sink = McapSink(path, chunk_size=1 << 16)
    sink.metadata("scenario", {"name": "cut"})
    sink.write(rc.TOPIC_INERTIAL_PARAMETERS, b"\x00\x01\x00\x00\x03\x00\x00\x00{}\x00", 0)
    for k in range(samples):
        t = k * 200_000
        sink.write(rc.TOPIC_CLOCK, cdr.encode_clock(t), t)
        sink.write(rc.TOPIC_JOINT_STATES,
                   cdr.encode_joint_state(t, rc.JOINT_NAMES, (k, 0.0, 0.0), (0.0, k, 0.0)), t)
    sink.finish()


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]


def test_recovery_keeps_every_complete_chunk_wherever_the_file_was_cut(tmp_path):
    """Cut a closed recording at many places (inside chunks, message indexes, between records,
    inside the summary): the recovered file is valid, indexed, marked incomplete, and holds a
    prefix of the original messages in file order: all of those in complete chunks."""
    full = tmp_path / "full.mcap"
    _recording(full, 4_000)
    original = _messages(full)
    data = full.read_bytes()
    for frac in (0.1, 0.13, 0.37, 0.5, 0.61, 0.88, 0.97, 0.999):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[:int(len(data) * frac)])
        assert not is_closed(cut)
        checked = tmp_path / f"checked{frac}.mcap"
        recover(cut, checked, verify=True)           # every chunk decompressed and checked
        kept = recover(cut)                          # chunks with whole indexes copied as is
        assert cut.read_bytes() == checked.read_bytes(), frac
        assert is_closed(cut)
        got = _messages(cut)                       # the mcap library reads it, by its index
        got_sorted = sorted(got, key=lambda m: m[1])
        assert got_sorted == sorted(original[:len(got)], key=lambda m: m[1]), frac
        counts = topic_counts(cut)                 # Statistics true to the file
        assert sum(counts.values()) == len(got)
        assert counts[rc.TOPIC_CLOCK] == kept.counts[rc.TOPIC_CLOCK]
        rec = read_metadata(cut)["recording"]
        assert rec["complete"] is False and rec["recovered"] is True
        assert read_metadata(cut)["scenario"] == {"name": "cut"}
    # the last chunk can only be lost if the cut is inside it: a cut in the summary keeps all
    cut = tmp_path / "summary_cut.mcap"
    cut.write_bytes(data[:-40])
    recover(cut)
    assert len(_messages(cut)) == len(original)


def test_a_damaged_chunk_is_found_by_verify_and_nothing_after_it_is_kept(tmp_path):
    """Flip one byte inside the compressed data of the third chunk: the fast copy cannot see
    it, ``verify`` stops before that chunk and keeps the two before it."""
    full = tmp_path / "full.mcap"
    _recording(full, 4_000)
    data = bytearray(full.read_bytes())
    chunk_starts = []
    pos = 8
    while len(chunk_starts) < 3:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunk_starts.append(pos)
        pos += 9 + length
    data[chunk_starts[2] + 200] ^= 0xFF
    cut = tmp_path / "damaged.mcap"
    cut.write_bytes(bytes(data[:-100]))
    kept = recover(cut, tmp_path / "checked.mcap", verify=True)
    assert kept.chunks == 2 and "does not check out" in kept.reason
    assert len(_messages(tmp_path / "checked.mcap")) == sum(kept.counts.values())


def test_recovery_refuses_what_is_not_mcap(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="not an MCAP"):
        recover(bad)


def test_a_recovery_without_room_for_its_copy_leaves_the_cut_file_as_it_was(tmp_path):
    """Every user of :func:`recover` when the disk is full (the copy it writes is symlinked to
    /dev/full): the function raises the write's error and leaves neither a partial copy nor a
    changed file; the orchestrator names it in the run's message; ``score.py --recover`` says
    it in one line."""
    from scenarios.backends.orchestrator import _closed_outcome
    full = tmp_path / "full.mcap"
    _recording(full, 4_000)
    cut = tmp_path / "pid.mcap"
    raw = full.read_bytes()[: full.stat().st_size // 2]

    def cut_again() -> Path:
        cut.write_bytes(raw)
        (tmp_path / "pid.mcap.recovering").symlink_to("/dev/full")
        return cut
    with pytest.raises(OSError) as err:
        recover(cut_again())
    assert err.value.errno == 28
    assert cut.read_bytes() == raw and sorted(p.name for p in tmp_path.iterdir()) == [
        "full.mcap", "pid.mcap"]
    outcome = _closed_outcome("pid", cut_again(), "failed", "node recorder failed", 0.0)
    assert not outcome.recovered and "recording not recovered: no room" in outcome.message
    assert "score.py --recover" in outcome.message and cut.read_bytes() == raw
    p = subprocess.run([sys.executable, str(ROOT / "scenarios" / "score.py"), "--recover",
                        str(cut_again()), "--no-plots"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    (line,) = p.stderr.strip().splitlines()
    assert "the disk filled up" in line and "not recovered" in line, line
    assert cut.read_bytes() == raw


def test_an_interrupted_in_process_run_is_marked_incomplete_with_true_counts(tmp_path):
    """Ctrl-C (the stop event) between blocks: the file says it is incomplete, and its
    Statistics count exactly the messages in it."""
    from scenarios.config import find_scenario, load_scenario, resolve
    from scenarios.backends.inprocess import record
    r = resolve(load_scenario(find_scenario("fault")), controllers=["pid"], duration_s=1.0)
    stop = threading.Event()
    mcap = tmp_path / "pid.mcap"

    def progress(t_s: float, k: int, n: int) -> None:
        stop.set()                                 # after the first block

    status, _ = record(r, "pid", mcap, progress, block_samples=1000, stop=stop)
    assert status == "interrupted"
    rec = read_metadata(mcap)["recording"]
    assert rec["complete"] is False and rec["status"] == "interrupted"
    counts = topic_counts(mcap)
    real = {}
    for topic, _, _ in _messages(mcap):
        real[topic] = real.get(topic, 0) + 1
    assert counts[rc.TOPIC_JOINT_STATES] == 1000 == real[rc.TOPIC_JOINT_STATES]
    assert {t: n for t, n in counts.items() if n} == real == {t: n for t, n in
                                                             rec["counts"].items() if n}


# ----------------------------------------------------------------------------- output folder
def test_one_output_folder_holds_one_run_and_the_lock_dies_with_its_holder(tmp_path):
    held = lock_folder(tmp_path)
    with pytest.raises(FolderBusy, match=f"in use by another run \\(pid {os.getpid()}\\)"):
        lock_folder(tmp_path)
    held.close()
    lock_folder(tmp_path).close()
    child = subprocess.Popen([sys.executable, "-c", "import sys, time; sys.path.insert(0, %r); "
                              "from scenarios.backends._domain import lock_folder; "
                              "l = lock_folder(__import__('pathlib').Path(%r)); print('held', "
                              "flush=True); time.sleep(600)" % (str(ROOT), str(tmp_path))],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "held"
        with pytest.raises(FolderBusy):
            lock_folder(tmp_path)
    finally:
        child.kill()
        child.wait()
    lock_folder(tmp_path).close()                   # the holder died, so did its lock


SCENARIO = """\
name: robust
duration_s: {duration}
control_rate_hz: 2000
controllers: [{controller}]
watchdog_timeout_s: {watchdog}
faults:
  joint_1:
    bias: {{start_s: 0.1, expression: "{expression}"}}
output_dir: {out}
"""


def _scenario(tmp: Path, duration: float = 0.5, expression: str = "1.0",
              watchdog: float = 10.0, controller: str = "ppc") -> Path:
    """A run of ``controller``; long runs (the signal tests) use PID, which runs for ever at
    2 kHz, where the PC leaves its Nussbaum lobe and diverges after ~31 s: a run that ends by
    itself before the signal arrives would test nothing."""
    f = tmp / "robust.yaml"
    f.write_text(SCENARIO.format(duration=duration, expression=expression, out=tmp / "out",
                                 watchdog=watchdog, controller=controller))
    return f


def test_a_second_run_into_the_same_folder_refuses_at_once(procs, tmp_path):
    f = _scenario(tmp_path)
    held = lock_folder(tmp_path / "out")
    try:
        p = procs.start(RUN + [str(f), "--backend", "inprocess"])
        out, err = p.communicate(timeout=120)
    finally:
        held.close()
    assert p.returncode == 2 and "is in use by another run" in err and out == "", out + err
    assert not (tmp_path / "out" / "ppc.mcap").exists()


# ----------------------------------------------------------------------------- failing nodes
@pytest.mark.parametrize("backend", ["composed", "processes", "inprocess"])
def test_a_failing_bias_names_the_fault_injector_and_still_scores_the_run(procs, tmp_path,
                                                                           backend):
    """log(-1) is not finite: the injector fails at t = 0.1 s. Every backend names it and its
    reason (not the plant's watchdog, which would fire only 10 s later), and leaves a closed
    recording of the samples before the failure and a summary that says so."""
    f = _scenario(tmp_path, duration=1.0, expression="log(-1)")
    p = procs.start(RUN + [str(f), "--backend", backend])
    out, err = p.communicate(timeout=300)
    out = " ".join(out.split())                    # rich wraps long lines
    assert p.returncode == 1, out + err
    assert "node fault_injector failed (protocol)" in out and "log(-1)" in out, out + err
    assert "watchdog" not in out
    mcap = tmp_path / "out" / "ppc.mcap"
    assert read_metadata(mcap)["recording"]["complete"] is False
    assert topic_counts(mcap)[rc.TOPIC_JOINT_STATES] >= 200      # samples 0 .. 0.1 s at 2 kHz
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    run = summary["runs"][0]
    assert summary["status"] == "failed" and run["status"] == "failed"
    assert "fault_injector" in run["message"] and run["samples"] >= 200


def _wait_for_samples(mcap: Path, size: int = 150_000, timeout_s: float = 300.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not (mcap.exists() and mcap.stat().st_size > size):
        time.sleep(0.1)
    assert mcap.exists() and mcap.stat().st_size > size, "the run never got under way"


def test_a_frozen_controller_is_named_by_the_watchdog(procs, tmp_path):
    f = _scenario(tmp_path, duration=60.0, watchdog=3.0, controller="pid")
    p = procs.start(RUN + [str(f), "--backend", "processes"])
    _wait_for_samples(tmp_path / "out" / "pid.mcap")
    ctrl = [k for k in _descendants(p.pid) if "ppc_controller_node.node" in _cmdline(k)]
    assert ctrl, "no controller process"
    os.kill(ctrl[0], signal.SIGSTOP)
    try:
        out, err = p.communicate(timeout=120)
    finally:
        try:
            os.kill(ctrl[0], signal.SIGCONT)
        except ProcessLookupError:
            pass
    out = " ".join(out.split())
    assert p.returncode == 1, out + err
    # the recorder tells who has not answered; if the controller froze between delivering its
    # command to the recorder and to the injector, the injector looks late, and the stopped
    # process is named besides
    assert "watchdog" in out and "has not answered it on" in out, out + err
    assert "node ppc_controller's process is stopped" in out, out + err


@pytest.mark.parametrize("backend", ["composed", "inprocess"])
def test_kill_9_of_the_recording_process_leaves_a_recovered_indexed_mcap(procs, tmp_path,
                                                                         backend):
    """The process that holds the recorder dies without closing the file: the orchestrator
    names it, recovers every complete chunk into a valid, indexed MCAP marked incomplete, and
    writes the summary."""
    f = _scenario(tmp_path, duration=600.0 if backend == "inprocess" else 60.0,
                  controller="pid")
    p = procs.start(RUN + [str(f), "--backend", backend])
    mcap = tmp_path / "out" / "pid.mcap"
    _wait_for_samples(mcap, size=1_500_000 if backend == "inprocess" else 150_000)
    module = "scenarios.backends.composed" if backend == "composed" else "scenarios.backends.inprocess"
    victim = [k for k in _descendants(p.pid) if module in _cmdline(k)]
    assert victim, "no run process"
    os.kill(victim[0], signal.SIGKILL)
    out, err = p.communicate(timeout=120)
    out = " ".join(out.split())
    assert p.returncode == 1, out + err
    assert "was killed by SIGKILL" in out and "recording recovered" in out, out + err
    assert is_closed(mcap)
    n = topic_counts(mcap)[rc.TOPIC_JOINT_STATES]
    assert n > 0 and read_metadata(mcap)["recording"]["recovered"] is True
    with open(mcap, "rb") as fh:                   # indexed reading through the mcap library
        summary = make_reader(fh).get_summary()
        assert summary.chunk_indexes and summary.statistics.message_count > 0
    runs = json.loads((tmp_path / "out" / "summary.json").read_text())["runs"]
    assert runs[0]["status"] == "failed" and runs[0]["samples"] == n


@pytest.mark.parametrize("backend", ["processes", "composed", "inprocess"])
def test_sigterm_to_run_py_stops_everything_and_writes_the_summary(procs, tmp_path, backend):
    f = _scenario(tmp_path, duration=600.0 if backend == "inprocess" else 60.0,
                  controller="pid")
    p = procs.start(RUN + [str(f), "--backend", backend])
    mcap = tmp_path / "out" / "pid.mcap"
    _wait_for_samples(mcap, size=1_500_000 if backend == "inprocess" else 150_000)
    family = _descendants(p.pid)
    os.kill(p.pid, signal.SIGTERM)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "interrupted" in out, out + err
    assert not _alive(family), [_cmdline(k) for k in _alive(family)]
    rec = read_metadata(mcap)["recording"]
    # closed by its own writer within the grace period, not killed and recovered afterwards
    assert is_closed(mcap) and rec["complete"] is False and not rec.get("recovered"), out
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["runs"][0]["samples"] > 0
    # stopped: out at once, the runs listed with what their recordings hold, scored later
    assert summary["scored"] is False and "score.py" in out
    assert summary["runs"][0]["samples"] == topic_counts(mcap)[rc.TOPIC_JOINT_STATES]


@pytest.mark.parametrize("backend,sig,status", [
    ("processes", signal.SIGINT, "interrupted"), ("composed", signal.SIGINT, "interrupted"),
    *[(b, STOP_FAILED, "failed") for b in ("processes", "composed", "inprocess")]])
def test_a_signal_to_the_host_process_itself_ends_the_run_cleanly(procs, tmp_path, backend, sig,
                                                                  status):
    """Ctrl-C reaches the host process alone (a user's kill -INT), or the orchestrator's
    STOP_FAILED (the run failed in another of its processes): rclpy's EventsExecutor never
    returns while lock-step events flow, so this is seen only if the signal wakes its spin.
    The host closes its recording itself, with the status the signal gives, and the command
    fails naming the run."""
    duration = 600.0 if backend == "inprocess" else 60.0
    f = _scenario(tmp_path, duration=duration, controller="pid")
    p = procs.start(RUN + [str(f), "--backend", backend])
    mcap = tmp_path / "out" / "pid.mcap"
    _wait_for_samples(mcap, size=1_500_000 if backend == "inprocess" else 150_000)
    module = "scenarios.backends." + ("inprocess" if backend == "inprocess" else "composed")
    host = [k for k in _descendants(p.pid) if module in _cmdline(k)]
    assert host, "no host process"
    os.kill(host[0], sig)
    out, err = p.communicate(timeout=120)
    out = " ".join(out.split())
    assert p.returncode == 1 and "run interrupted: pid" in out, out + err
    rec = read_metadata(mcap)["recording"]
    assert is_closed(mcap) and rec["complete"] is False and not rec.get("recovered"), out
    assert rec["status"] == status
    n = topic_counts(mcap)[rc.TOPIC_JOINT_STATES]
    assert 0 < n < duration * 2000                # stopped before the end of the run
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["runs"][0]["status"] == "interrupted" and summary["runs"][0]["samples"] == n


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_while_a_node_is_being_built_ends_its_process_quietly(procs, sig):
    """The orchestrator stops a run's other processes when one fails at its start, perhaps
    while they still build their nodes (compile kernels, make publishers on a context that
    the signal shut down): the process ends without a traceback."""
    code = ("import os, signal, sys, time\n"
            "from rclpy.node import Node\n"
            "from graph_common import ros_common as rc\n"
            "def make():\n"
            f"    os.kill(os.getpid(), {int(sig)})\n"
            "    time.sleep(0.2)\n"
            "    node = Node('built_after_a_stop')\n"
            "    node.create_publisher(rc.JointState, '/joint_states', 10)\n"
            "    return node\n"
            "sys.exit(rc.run(make, []))\n")
    p = procs.start([sys.executable, "-c", code], cwd=ROOT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0 and "Traceback" not in out + err, out + err


@pytest.mark.parametrize("phase", ["starting", "started"])
def test_a_child_never_outlives_its_orchestrator_even_stuck_in_its_start(procs, tmp_path, phase):
    """The orchestrator killed by SIGKILL: a child still starting is killed with it, even one
    whose SIGTERM handler never runs (a start-up stuck in a library's C code, with the host's
    handler installed); a child that has started gets SIGTERM, which its host handles by
    closing its recording."""
    mark = tmp_path / "got SIGTERM"
    child = ("import os, signal, sys, time\n"
             "from graph_common.process import adopt_parent, started\n"
             "adopt_parent()\n"
             f"signal.signal(signal.SIGTERM, lambda *_: open({str(mark)!r}, 'w').close())\n"
             + ("started()\n" if phase == "started" else "")
             + "print('ready', flush=True)\n"
             "while True:\n"
             "    time.sleep(0.05)\n")
    parent = ("import os, subprocess, sys, time\n"
              "env = {**os.environ, 'PUMA_PPC_PARENT_PID': str(os.getpid())}\n"
              f"c = subprocess.Popen([sys.executable, '-c', {child!r}], env=env,\n"
              "                     stdout=subprocess.PIPE, text=True)\n"
              "assert c.stdout.readline() == 'ready\\n'\n"
              "print(c.pid, flush=True)\n"
              "time.sleep(1000)\n")
    p = procs.start([sys.executable, "-c", parent], cwd=ROOT)
    pid = int(p.stdout.readline())
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    try:
        deadline = time.monotonic() + 60
        while _alive([pid]) and not (phase == "started" and mark.exists()):
            assert time.monotonic() < deadline, "the child outlived its orchestrator"
            time.sleep(0.05)
        assert mark.exists() == (phase == "started")
    finally:                                    # it handled SIGTERM (or failed): it is ours
        if _alive([pid]):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize("module", ["puma_sim_node.node", "ppc_controller_node.node",
                                    "fault_injector_node.node", "scenarios.recording.recorder",
                                    "scenarios.backends.composed",
                                    "scenarios.backends.inprocess"])
def test_a_stop_signal_while_a_child_imports_its_modules_ends_it_quietly(procs, module):
    """The orchestrator stops a run's other processes when one fails at its start, perhaps
    while they still import numba and rclpy: each child is spawned with its stop signals held
    and attaches itself before any import (SIGINT then ends it by its default action), never
    a traceback, wherever in its start the signal lands (a child spawned without them held
    took a KeyboardInterrupt traceback in about half of these instants)."""
    from scenarios.backends.orchestrator import python_module
    for after_s in (0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.07, 0.1):
        p = procs.start(python_module(module), held=True, cwd=ROOT,
                        env={**procs.env, "PUMA_PPC_PARENT_PID": str(os.getpid())})
        time.sleep(after_s)                          # the interpreter's start, then imports
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
        assert p.returncode == -signal.SIGINT and "Traceback" not in out + err, (
            after_s, out + err)
