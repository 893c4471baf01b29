"""Every command has the same boundary (``scenarios/command.py``): a bad input or an
environment it cannot work in is one line on stderr and exit 2 with no traceback and nothing
made; Ctrl-C is one line and exit 130. Checked through the commands themselves, as a user
types them, with generated inputs for each of their numeric options."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

#: Each command with the arguments that start it (a cheap, valid call) and its numeric
#: options (each gets every bad number of :data:`BAD_NUMBERS`).
COMMANDS = {
    "run": ([str(ROOT / "scenarios/run.py"), "normal", "--backend", "inprocess"],
            ["--duration", "--seed", "--jobs", "--rtf", "--domain", "--live"]),
    "sweep": ([str(ROOT / "scenarios/sweep.py"), "severity"],
              ["--b2", "--seeds", "--duration", "--workers"]),
    "tune": ([str(ROOT / "scenarios/tune.py")], ["--trials", "--seed", "--workers"]),
    "paper": ([str(ROOT / "scenarios/paper.py")], ["--jobs", "--duration", "--cross-check-s"]),
    "experiments": (["-m", "scenarios.analysis.experiments"], ["--duration", "--workers"]),
}
BAD_NUMBERS = ["x", "-5", "nan", "1e400", ""]


def _one_line_refusal(p: subprocess.CompletedProcess, *, code: int = 2) -> str:
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == code, (p.returncode, p.stdout, p.stderr)
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    return lines[0]


def _run(argv: list[str], tmp_path: Path, env: dict | None = None, timeout: float = 300):
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", **(env or {})}
    return subprocess.run([PY, *argv], cwd=tmp_path, capture_output=True, text=True, env=env,
                          timeout=timeout)


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_bad_number_for_any_option_of_any_command_is_one_line(tmp_path, command):
    """Each numeric option of the command, given each bad number: one line naming the option
    (or the scenario key it sets), exit 2, no output folder."""
    argv, options = COMMANDS[command]
    cases = [(o, bad) for o in options for bad in BAD_NUMBERS]

    def one(case):
        option, bad = case
        out = tmp_path / f"out_{option.strip('-')}_{BAD_NUMBERS.index(bad)}"
        return case, out, _run([*argv, option, bad, "--out", str(out)], tmp_path)
    with ThreadPoolExecutor(4) as pool:
        for (option, bad), out, p in pool.map(one, cases):
            line = _one_line_refusal(p)
            assert line.startswith("error: ") and option.strip("-") in line, (bad, line)
            assert not out.exists(), (option, bad, line)


@pytest.mark.parametrize("command", list(COMMANDS) + ["score"])
def test_a_file_that_shadows_an_installed_library_is_one_line(tmp_path, command):
    """A ``yaml.py`` (or ``numpy.py``) on PYTHONPATH would be imported in place of PyYAML:
    named before any import, whatever the command."""
    argv = COMMANDS[command][0] if command != "score" else [str(ROOT / "scenarios/score.py"),
                                                             "x.mcap"]
    for name in ("yaml", "numpy"):
        shadow = tmp_path / name
        shadow.mkdir()
        (shadow / f"{name}.py").write_text("x = 1\n")
        p = _run([*argv, "--out", str(tmp_path / "out")], tmp_path, {"PYTHONPATH": str(shadow)})
        line = _one_line_refusal(p)
        assert str(shadow / f"{name}.py") in line and repr(name) in line, line
        assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["run", "sweep", "tune", "experiments"])
def test_an_output_folder_that_cannot_be_made_is_one_line_before_any_work(tmp_path, command):
    """The output folder is checked before the runs (not after an hour of them)."""
    argv = COMMANDS[command][0]
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    extra = ["--duration", "0.01"] if command != "tune" else ["--trials", "1"]
    for out in (blocker / "out", Path("/proc/self/new_folder")):
        p = _run([*argv, *extra, "--out", str(out)], tmp_path)
        line = _one_line_refusal(p)
        assert line.startswith("error: ") and str(out.parent) in line, line


def test_score_refuses_an_output_folder_it_cannot_write_before_it_scores(tmp_path):
    from scenarios.backends.inprocess import record
    from scenarios.config import load_scenario, resolve
    r = resolve(load_scenario(ROOT / "scenarios/normal.yaml"), controllers=["pid"],
                duration_s=0.01, output_dir=str(tmp_path / "runs"))
    mcap = tmp_path / "pid.mcap"
    record(r, "pid", str(mcap))
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for out in (blocker / "rescored", Path("/proc/self/rescored")):
        p = _run([str(ROOT / "scenarios/score.py"), str(mcap), "--out", str(out)], tmp_path)
        line = _one_line_refusal(p)
        assert str(out) in line and p.stdout == "", (line, p.stdout)


def test_a_duration_beyond_the_run_clock_is_one_line(tmp_path):
    for text in ("1e300", "1e19", "9.3e9"):
        f = tmp_path / "long.yaml"
        f.write_text(f"name: long\nduration_s: {text}\n")
        for extra in ([], ["--allow-large"]):
            p = _run([str(ROOT / "scenarios/run.py"), str(f), "--backend", "inprocess",
                      "--out", str(tmp_path / "out"), *extra], tmp_path)
            line = _one_line_refusal(p)
            assert "duration_s" in line, line
            assert not (tmp_path / "out").exists()


def test_an_unreachable_dask_scheduler_is_one_line(tmp_path):
    p = _run([str(ROOT / "scenarios/sweep.py"), "severity", "--b2", "0.1", "--controllers",
              "pid", "--duration", "6", "--dask", "tcp://127.0.0.1:1", "--out",
              str(tmp_path / "out")], tmp_path, timeout=120)
    line = _one_line_refusal(p)
    assert "--dask tcp://127.0.0.1:1" in line, line
    assert not (tmp_path / "out").exists()


def test_paper_only_on_a_fresh_folder_names_what_it_would_read(tmp_path):
    for argv in (["--only", "normal"], ["--report-only"]):
        out = tmp_path / "fresh"
        p = _run([str(ROOT / "scenarios/paper.py"), *argv, "--out", str(out)], tmp_path)
        line = _one_line_refusal(p)
        assert str(out / "summaries") in line and argv[0] in line, line
        assert not out.exists()


HELPED = {"run": "scenarios/run.py", "sweep": "scenarios/sweep.py", "tune": "scenarios/tune.py",
          "paper": "scenarios/paper.py", "experiments": "scenarios/analysis/experiments.py",
          "bench": "scenarios/bench.py", "bench_plant": "scenarios/bench_plant.py",
          "score": "scenarios/score.py"}


@pytest.mark.parametrize("command", list(HELPED))
def test_help_opens_with_the_commands_whole_first_paragraph(tmp_path, command):
    """--help describes the command by the whole first paragraph of its docstring (not its
    first line, which may stop mid-sentence), and exits 0."""
    import ast
    path = ROOT / HELPED[command]
    doc = ast.get_docstring(ast.parse(path.read_text()))
    first = " ".join(doc.split("\n\n")[0].split())
    argv = ["-m", "scenarios.analysis.experiments"] if command == "experiments" else [str(path)]
    p = _run([*argv, "--help"], tmp_path)
    assert p.returncode == 0, p.stderr
    assert first in " ".join(p.stdout.split()), (first, p.stdout)


JUDGED_AFTER_TS = {"paper": [str(ROOT / "scenarios/paper.py")],
                   "sweep severity": [str(ROOT / "scenarios/sweep.py"), "severity"],
                   "sweep sensors": [str(ROOT / "scenarios/sweep.py"), "sensors"],
                   "experiments": ["-m", "scenarios.analysis.experiments"]}


@pytest.mark.parametrize("seconds", ["0.2", "5"])
@pytest.mark.parametrize("command", list(JUDGED_AFTER_TS))
def test_a_command_that_judges_after_ts_refuses_a_horizon_that_ends_before_it(
        tmp_path, command, seconds):
    """The report, the sweeps and the experiments judge ‖e1‖ after Ts (5 s): a --duration up
    to Ts is one line naming Ts, before anything is made."""
    out = tmp_path / "out"
    p = _run([*JUDGED_AFTER_TS[command], "--duration", seconds, "--out", str(out)], tmp_path)
    line = _one_line_refusal(p)
    assert f"--duration {seconds}" in line and "Ts = 5 s" in line, line
    assert not out.exists()


def test_every_check_is_listed_by_run_check(tmp_path):
    from scenarios.preflight import CHECKS
    p = _run([str(ROOT / "scenarios/run.py"), "--check", "normal"], tmp_path)
    assert p.returncode == 0, p.stderr
    names = [ln.split()[0] for ln in p.stdout.splitlines() if not ln.startswith(" ")]
    assert names == [c.name for c in CHECKS]
    assert all(ln.split()[1] in ("ok", "skipped") for ln in p.stdout.splitlines()
               if not ln.startswith(" ")), p.stdout
    bad = _run([str(ROOT / "scenarios/run.py"), "--check"], tmp_path,
               {"NUMBA_CACHE_DIR": "/proc/self/no_cache"})
    assert bad.returncode == 2, bad.stdout + bad.stderr
    lines = bad.stdout.splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith("kernel-cache"))
    assert lines[at].split()[1] == "PROBLEM" and "/proc/self/no_cache" in lines[at + 1], lines


def _in_group(q, pgid: int) -> bool:
    try:
        return os.getpgid(q.pid) == pgid
    except OSError:
        return False


def _group_ends(pgid: int, what: str) -> None:
    """Nothing of the process group ``pgid`` is left within 10 s; else the test fails naming
    ``what`` and each process still in it."""
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return                                      # nothing of the group is left
        time.sleep(0.1)
    import psutil
    left = [f"{q.pid} {q.status()} parent {q.ppid()}: {q.name()}"
            for q in psutil.process_iter() if _in_group(q, pgid)]
    pytest.fail(f"a process of {what} outlived it: {left}")


def test_ctrl_c_during_a_sweep_is_one_line_and_exit_130_with_no_worker_left(procs, tmp_path):
    """Ctrl-C from a terminal reaches the command and its pool's workers (one process group):
    one line, exit 130, no worker's traceback, no worker left; the same for a SIGINT sent to
    the command alone. Whenever it comes (the imports, the runs)."""
    argv = [PY, str(ROOT / "scenarios/sweep.py"), "severity", "--controllers", "pid,ppc",
            "--duration", "60", "--workers", "2", "--out", str(tmp_path / "out")]
    for delay, group in ((0.5, True), (6.0, True), (6.0, False)):
        p = procs.start(argv, cwd=tmp_path)
        time.sleep(delay)
        if group:
            os.killpg(p.pid, signal.SIGINT)
        else:
            os.kill(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=60)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert p.returncode == 130, (delay, group, p.returncode, out, err)
        assert len(lines) == 1 and lines[0].startswith("interrupted"), err
        assert not (tmp_path / "out" / "severity.json").exists()
        _group_ends(p.pid, f"the sweep's group (delay {delay})")


_SLOW_START = """\
import os, signal, sys, threading, time
sys.path.insert(0, {root!r})
if __name__ == "__mp_main__":       # a pool worker starting: its imports take their time
    time.sleep(3.0)
from graph_common import process
from scenarios.analysis.tasks import pool_map


def task(x):
    return x


def executor_map(n):                # paper.py's run workers: an executor, interruptible
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn"),
                             initializer=process.worker_started, initargs=(True,)) as pool:
        with process.spawning():
            futures = [pool.submit(task, x) for x in range(n)]
        return [f.result() for f in futures]


if __name__ == "__main__":
    threading.Timer(1.0, os.killpg, (0, signal.SIGINT)).start()   # Ctrl-C to the group
    try:
        print(pool_map(task, range(4), workers=2) if {pool!r} == "pool_map" else executor_map(4))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
"""


@pytest.mark.parametrize("pool", ["pool_map", "executor"])
def test_a_ctrl_c_while_the_pool_workers_start_reaches_the_command_alone(procs, tmp_path, pool):
    """The workers of ``pool_map`` (the sweeps) and of ``paper.py``'s executor start with the
    stop signals held (``process.spawning``, ``process.worker_started``): a Ctrl-C to the
    process group while they are still starting (their imports: here 3 s, the Ctrl-C at 1 s)
    stops the command, which says so once, and no worker prints a line or a traceback or
    outlives it."""
    script = tmp_path / "slow_start.py"
    script.write_text(_SLOW_START.format(root=str(ROOT), pool=pool))
    p = procs.start([PY, str(script)], cwd=tmp_path)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err.split() == ["interrupted"], (p.returncode, out, err)
    _group_ends(p.pid, "the pool's command")


def test_a_command_imported_by_a_caller_does_not_adopt_its_orphans():
    """Importing a command (a test, a script of the user's) leaves the caller as it was: only
    a command run as a script becomes the subreaper of its runs (an importing pytest worker
    once adopted a sweep's pool workers and kept them as zombies)."""
    code = ("import ctypes, sys; sys.path.insert(0, %r)\n"
            "import scenarios.run, scenarios.sweep, scenarios.score\n"
            "v = ctypes.c_int(-1)\n"
            "ctypes.CDLL('libc.so.6').prctl(37, ctypes.byref(v))\n"   # PR_GET_CHILD_SUBREAPER
            "print(v.value)" % str(ROOT))
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert out.returncode == 0 and out.stdout.strip() == "0", out.stdout + out.stderr
