"""score.py's exit code tells the truth: a file it could not score is named in one line and the
exit is 1 (the others are scored and written); a recording a run is still writing is never
touched. The damaged files are generated: bits flipped across a recording, cuts at many places,
files of other tools, empty ones."""
from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.writer import Writer

from scenarios.backends._domain import folder_holder, lock_folder

ROOT = Path(__file__).resolve().parents[1]
SCORE = [sys.executable, str(ROOT / "scenarios" / "score.py")]


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """A small closed recording of an in-process run, in many chunks."""
    from scenarios.backends.inprocess import record
    from scenarios.config import load_scenario, resolve
    d = tmp_path_factory.mktemp("good")
    r = resolve(load_scenario(ROOT / "scenarios" / "normal.yaml"), controllers=["pid"],
                duration_s=0.2, output_dir=str(d))
    record(r, "pid", str(d / "pid.mcap"))
    return d / "pid.mcap"


def _score(files: list[Path], cwd: Path, *extra: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return subprocess.run([*SCORE, *map(str, files), "--no-plots", "--out", str(cwd / "out"),
                           *extra], cwd=cwd, capture_output=True, text=True, env=env,
                          timeout=300)


def _flipped(src: Path, dst: Path, rng: random.Random) -> Path:
    """``src`` with one bit flipped in its data part (past the header, before the summary)."""
    data = bytearray(src.read_bytes())
    at = rng.randrange(len(data) // 10, len(data) * 6 // 10)
    data[at] ^= 1 << rng.randrange(8)
    dst.write_bytes(bytes(data))
    return dst


def _foreign(path: Path) -> Path:
    """A valid MCAP file another tool wrote: a JSON channel, no metadata of a run."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start("x-profile", "another tool")
        schema = w.register_schema("Point", "jsonschema", b'{"type": "object"}')
        channel = w.register_channel("/points", "json", schema)
        for k in range(50):
            w.add_message(channel, k, json.dumps({"x": k}).encode(), k)
        w.finish()
    return path


def _empty(path: Path) -> Path:
    """A closed MCAP file with no message at all."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start("ros2", "nothing")
        w.finish()
    return path


def _damaged(good: Path, d: Path) -> list[tuple[Path, tuple[str, ...]]]:
    """Damaged files (each with the extra options it needs): flipped bits at seeded places,
    a foreign and an empty file, cuts recovered to nothing."""
    rng = random.Random(7)
    out = [(_flipped(good, d / f"flip{i}.mcap", rng), ()) for i in range(6)]
    out += [(_foreign(d / "foreign.mcap"), ()), (_empty(d / "empty.mcap"), ())]
    data = good.read_bytes()
    for frac in (0.02, 0.05):                        # cut inside the first chunk
        cut = d / f"cut{int(frac * 100)}.mcap"
        cut.write_bytes(data[:int(len(data) * frac)])
        out.append((cut, ("--recover",)))
    return out


def test_each_file_that_cannot_be_scored_is_named_and_the_exit_is_1(good, tmp_path):
    cases = _damaged(good, tmp_path)
    bad = []
    for path, extra in cases:
        wd = tmp_path / f"wd_{path.stem}"
        wd.mkdir()
        p = _score([path], wd, *extra)
        if p.returncode == 0:                        # a flip in padding may change nothing
            bad.append(path.name)
            continue
        lines = p.stderr.strip().splitlines()
        assert p.returncode in (1, 2) and len(lines) == 1, (path.name, p.returncode, p.stderr)
        assert "Traceback" not in p.stderr and path.name in lines[0], (path.name, p.stderr)
    flips = [n for n in bad if n.startswith("flip")]
    assert len(bad) == len(flips) and len(flips) <= 2, bad     # at most a harmless flip or two


def test_the_good_files_beside_a_damaged_one_are_scored_and_written(good, tmp_path):
    foreign = _foreign(tmp_path / "foreign.mcap")
    p = _score([good, foreign], tmp_path)
    assert p.returncode == 1, (p.stdout, p.stderr)
    line = p.stderr.strip()
    assert "\n" not in line and "not scored" in line and "foreign.mcap" in line, line
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    scored = [r for r in summary["runs"] if "rms_rad" in r]
    assert [r["controller"] for r in scored] == ["pid"] and scored[0]["samples"] == 1000
    assert _score([good], tmp_path, "--overwrite").returncode == 0


def test_a_recording_a_run_is_still_writing_is_never_recovered(good, tmp_path):
    """A cut file in a folder whose lock a live run holds: refused naming the holder; the
    file is unchanged and nothing is written."""
    run = tmp_path / "run"
    run.mkdir()
    cut = run / "pid.mcap"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    before = cut.read_bytes()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; sys.path.insert(0, %r)\n"
        "from scenarios.backends._domain import lock_folder\n"
        "lock = lock_folder(__import__('pathlib').Path(%r)); print('held', flush=True)\n"
        "time.sleep(120)") % (str(ROOT), str(run))], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert folder_holder(cut) == str(holder.pid)
        p = _score([cut], tmp_path, "--recover")
        assert p.returncode == 2 and f"pid {holder.pid}" in p.stderr, p.stderr
        assert cut.read_bytes() == before and not (tmp_path / "out").exists()
    finally:
        holder.kill()
        holder.wait()
    assert folder_holder(cut) is None                # the lock died with its holder
    lock_folder(run).close()                         # and is free again
