"""A recording is scored in one streaming pass (``scenarios/analysis/scoring.py``): memory that
does not grow with its length, the same sums as the arrays in memory, a file it cannot align
refused by name, and a scoring that ran out of memory said as such, with a non-zero exit."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graph_common import conventions as rc
from graph_common.formats import cdr
from graph_common.formats.mcap_reader import read_tapes

ROOT = Path(__file__).resolve().parents[1]

#: Peak memory of scoring a run, measured in a fresh interpreter: (samples, ru_maxrss [KiB]).
PEAK = """
import json, resource, sys
from scenarios.analysis.scoring import load_run, score_run
run = load_run(sys.argv[1])
row = score_run(run, sys.argv[1])
print(json.dumps({"kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "samples": row["samples"], "kept": len(run.t)}))
"""


def _record(tmp_path: Path, seconds: float, name: str) -> Path:
    from scenarios.backends.inprocess import record
    from scenarios.config import find_scenario, load_scenario, resolve
    r = resolve(load_scenario(find_scenario("fault")), controllers=["ppc_deadzone"],
                duration_s=seconds, output_dir=str(tmp_path))
    path = tmp_path / f"{name}.mcap"
    record(r, "ppc_deadzone", path)
    return path


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> dict[str, Path]:
    """A short and a ten times longer recording (over several scoring blocks) of one run."""
    d = tmp_path_factory.mktemp("streaming")
    return {"short": _record(d, 12.0, "short"), "long": _record(d, 120.0, "long")}


def _peak(path: Path) -> dict:
    out = subprocess.run([sys.executable, "-c", PEAK, str(path)], capture_output=True,
                         text=True, cwd=ROOT, timeout=600, check=True).stdout
    return json.loads(out.splitlines()[-1])


def test_scoring_memory_does_not_grow_with_the_recording(recordings):
    """Ten times the samples (60 k -> 600 k) costs scoring under 64 MiB more at its peak
    (reading the whole run into arrays cost about 1.85 KB a sample: about 1 GB more here),
    and the figures keep about FIGURE_POINTS samples of either."""
    from scenarios.analysis.scoring import FIGURE_POINTS
    short, long = _peak(recordings["short"]), _peak(recordings["long"])
    assert (short["samples"], long["samples"]) == (60_000, 600_000)
    assert long["kib"] - short["kib"] < 64 * 1024, (short, long)
    for p in (short, long):
        assert FIGURE_POINTS <= p["kept"] <= 2 * FIGURE_POINTS + 1, p


def _arrays(path: Path):
    """The run's aligned arrays all in memory (the whole file read at once)."""
    tapes = read_tapes(path, [rc.TOPIC_JOINT_STATES, rc.TOPIC_REFERENCE,
                              rc.TOPIC_EFFORT_COMMAND])
    js = tapes[rc.TOPIC_JOINT_STATES]

    def at(topic, field):
        tape = tapes[topic]
        out = np.full((len(js.t_ns), 3), np.nan)
        idx = np.searchsorted(js.t_ns, tape.t_ns)
        out[idx] = getattr(tape, field)
        return out
    return (js.t_ns * 1e-9, js.position, js.velocity, at(rc.TOPIC_REFERENCE, "position"),
            at(rc.TOPIC_EFFORT_COMMAND, "effort"))


def test_the_streamed_scores_are_those_of_the_arrays_in_memory_to_the_bit(recordings):
    """Over many blocks and chunk boundaries: score_run of the streamed recording equals
    score_arrays of the whole arrays, every metric exactly (the same block sums)."""
    from scenarios.analysis.scoring import BLOCK, load_run, score_arrays, score_run
    path = recordings["long"]
    run = load_run(path)
    assert run.scores["samples"] > 5 * BLOCK
    row = score_run(run, path)
    b = run.bound
    whole = score_arrays(*_arrays(path), b.settling_time_s, b.gamma1,
                         run.resolved.max_speed_rad_s)
    assert {k: row[k] for k in whole} == whole
    # and kept samples are the run's own, every stride-th and the last
    t, q = _arrays(path)[:2]
    assert np.array_equal(run.t[:-1], t[::run.stride][:len(run.t) - 1])
    assert run.t[-1] == t[-1] and np.array_equal(run.q[-1], q[-1])


def test_a_message_trailing_past_the_scored_samples_is_refused_by_name(tmp_path, monkeypatch):
    """A topic's message that comes in the file after its sample was scored (more than TRAIL
    samples behind /joint_states) is not silently dropped: the file is refused, naming it.
    (Small blocks, trail and reading groups, so that a small file has many.)"""
    from mcap.writer import Writer

    from graph_common.formats import mcap_reader
    from scenarios.analysis import scoring
    monkeypatch.setattr(scoring, "BLOCK", 1000)
    monkeypatch.setattr(scoring, "TRAIL", 100)
    monkeypatch.setattr(mcap_reader, "GROUP", 300)
    path = tmp_path / "trailing.mcap"
    n = 5000
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=8192)               # many chunks
        w.start("ros2", "test")
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"")
        js = w.register_channel(rc.TOPIC_JOINT_STATES, "cdr", sid)
        ref = w.register_channel(rc.TOPIC_REFERENCE, "cdr", sid)
        zero = (0.0, 0.0, 0.0)
        for k in range(n):
            w.add_message(js, k * 1000, cdr.encode_joint_state(k * 1000, rc.JOINT_NAMES,
                                                                zero, zero, zero), k * 1000)
        w.add_message(ref, n * 1000, cdr.encode_joint_state(5000, rc.JOINT_NAMES, zero),
                      n * 1000)                     # sample 5's reference, at the very end
        w.finish()
    _, blocks = scoring._aligned_blocks(path, rc.TOPIC_CONTROLLER_DIAGNOSTICS)
    with pytest.raises(ValueError, match=r"/ppc_controller/reference has a message stamped "
                                         r"5000 ns .* behind /joint_states"):
        list(blocks)


def test_the_aligned_blocks_are_those_of_a_whole_file_alignment(tmp_path, monkeypatch):
    """The streamed alignment, whatever each topic does, is the alignment of the whole file
    on the /joint_states stamps (a row where a topic has a message at that stamp, NaN where
    it has none): a topic one sample behind in the file (the lock-step case), one that
    misses stamps, one with messages at stamps /joint_states does not have, one that comes
    in a different order. (Small blocks, trail and reading groups, so that a small file has
    many; every block must match, the lock-step ones and the others.)"""
    from mcap.writer import Writer

    from graph_common.formats import mcap_reader
    from scenarios.analysis import scoring
    monkeypatch.setattr(scoring, "BLOCK", 1000)
    monkeypatch.setattr(scoring, "TRAIL", 100)
    monkeypatch.setattr(mcap_reader, "GROUP", 300)
    n = 5000
    stamps = np.arange(n, dtype=np.int64) * 1000
    rng = np.random.default_rng(7)
    values = {t: rng.normal(size=(n, 3)) for t in (rc.TOPIC_REFERENCE, rc.TOPIC_EFFORT_COMMAND,
                                                   rc.TOPIC_APPLIED_EFFORT)}
    missing = {int(k) for k in rng.choice(n, 60, replace=False)}
    swapped = {int(k) for k in rng.choice(n - 1, 40, replace=False)}
    path = tmp_path / "mixed.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=8192)
        w.start("ros2", "test")
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"")
        ch = {t: w.register_channel(t, "cdr", sid) for t in (rc.TOPIC_JOINT_STATES, *values)}

        def put(topic, k, stamp=None, **arrays):
            t = int(stamps[k]) if stamp is None else stamp
            w.add_message(ch[topic], t, cdr.encode_joint_state(t, rc.JOINT_NAMES, **arrays), t)
        for k in range(n):
            put(rc.TOPIC_JOINT_STATES, k, position=tuple(stamps[k] + np.arange(3.0)),
                velocity=(1.0, 2.0, 3.0))
            if k >= 1:                                   # one sample behind, every sample
                put(rc.TOPIC_EFFORT_COMMAND, k - 1,
                    effort=tuple(values[rc.TOPIC_EFFORT_COMMAND][k - 1]))
            if k not in missing:
                put(rc.TOPIC_REFERENCE, k, position=tuple(values[rc.TOPIC_REFERENCE][k]))
            if k % 250 == 3:                             # a stamp that is no sample
                put(rc.TOPIC_APPLIED_EFFORT, k, stamp=int(stamps[k]) + 500, effort=(9.0,) * 3)
            if k - 1 in swapped or k in swapped:         # samples k, k + 1 in reverse order
                if k in swapped:
                    continue
                order = (k, k - 1)
            else:
                order = (k,)
            for j in order:
                put(rc.TOPIC_APPLIED_EFFORT, j, effort=tuple(values[rc.TOPIC_APPLIED_EFFORT][j]))
        put(rc.TOPIC_EFFORT_COMMAND, n - 1, effort=tuple(values[rc.TOPIC_EFFORT_COMMAND][n - 1]))
        w.finish()
    _, blocks = scoring._aligned_blocks(path, rc.TOPIC_CONTROLLER_DIAGNOSTICS)
    got = [np.concatenate(c) for c in zip(*blocks)]
    want = {t: v.copy() for t, v in values.items()}
    want[rc.TOPIC_REFERENCE][sorted(missing)] = np.nan
    assert np.array_equal(got[0], stamps)
    assert np.array_equal(got[1], stamps[:, None] + np.arange(3.0))
    for topic, col in zip((rc.TOPIC_REFERENCE, rc.TOPIC_EFFORT_COMMAND,
                           rc.TOPIC_APPLIED_EFFORT), got[3:6]):
        assert np.array_equal(col, want[topic], equal_nan=True), topic
    assert np.isnan(got[6]).all()                    # no diagnostics recorded


def test_a_scoring_out_of_memory_is_said_as_such_and_never_as_a_damaged_file(monkeypatch,
                                                                             recordings):
    """MemoryError while a chunk decompresses is not "chunk data does not decompress": it
    passes through the reader, and the summary names it as out of memory, the run unscored."""
    from rich.console import Console

    from graph_common.formats import mcap_writer
    from graph_common.formats.mcap_writer import ChunkHead
    from scenarios.analysis.summary import score_recordings, unscored

    class NoMemory:
        class ZstdDecompressor:
            def decompress(self, *_, **__):
                raise MemoryError
    monkeypatch.setattr(mcap_writer, "zstandard", NoMemory)
    with pytest.raises(MemoryError):
        mcap_writer.chunk_body(ChunkHead(0, 0, 9, 0, "zstd", b"x"))
    out = recordings["short"].parent / "oom"
    summary = score_recordings([recordings["short"]], out, plots=False,
                               console=Console(file=open(os.devnull, "w")))
    (bad,) = unscored(summary)
    assert "out of memory while scoring it" in bad and "decompress" not in bad, bad


def test_run_py_exits_1_when_a_completed_run_could_not_be_scored(tmp_path):
    """The run completed and its recording is there, but scoring it failed: run.py says which
    and why, and its exit is 1, never 0."""
    script = ("import sys\nimport scenarios.analysis.summary as s\n"
              "def load_run(path):\n    raise MemoryError\n"
              "s.load_run = load_run\nfrom scenarios import run\n"
              f"sys.exit(run.main(['normal.yaml', '--controllers', 'pid', '--duration', '0.2', "
              f"'--backend', 'inprocess', '--no-plots', '--out', {str(tmp_path / 'o')!r}]))\n")
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "COLUMNS": "200"}
    res = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                         text=True, timeout=600, env=env)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "not scored:" in res.stdout and "out of memory while scoring it" in res.stdout
    assert (tmp_path / "o" / "pid.mcap").is_file()


def _same_run(a, b) -> None:
    """Every field of two Runs equal: arrays to the bit (NaN where NaN), documents exactly."""
    import dataclasses
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), f.name
        elif isinstance(x, dict):
            assert json.dumps(x, sort_keys=True) == json.dumps(y, sort_keys=True), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("scenario, controller, seconds", [
    ("normal", "pid", 30.0),                      # over two scoring blocks
    ("fault", "ppc", 3.0),
    ("initial_out_of_bound", "ppc", 1.0),         # diverges at its start
    ("sensor_noise", "ppc_deadzone", 1.0),        # a measured path
    ("backlash", "logblf", 1.0),
])
def test_a_run_scored_as_it_is_recorded_is_the_run_read_back_from_its_file(
        tmp_path, scenario, controller, seconds):
    """``record(..., scored=[])`` (what paper.py's run workers do, instead of reading every
    recording back) gives the Run that ``load_run`` of the file gives: its scores, its
    diagnostics, its kept samples and its metadata, to the bit; the worker's answer carries
    the run's compute (the worker's process time over the run)."""
    from scenarios.analysis.scoring import load_run
    from scenarios.config import find_scenario, load_scenario, resolve
    from scenarios.paper import _record_one
    r = resolve(load_scenario(find_scenario(scenario)), controllers=[controller],
                duration_s=seconds, output_dir=str(tmp_path))
    status, wall, _, run, _, cpu = _record_one(r, controller, str(tmp_path / "run.mcap"))
    assert 0.0 < cpu and wall > 0.0, (cpu, wall)
    _same_run(run, load_run(tmp_path / "run.mcap"))
    if scenario == "initial_out_of_bound":
        assert run.scores["diverged_at_s"] is not None
