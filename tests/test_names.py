"""Paths and names are text: printed as they are (never read as rich markup or emoji codes),
a path that is there but is not a scenario file named for what it is, and a user's file in an
output folder never replaced silently."""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = [sys.executable, str(ROOT / "scenarios" / "run.py")]
SCORE = [sys.executable, str(ROOT / "scenarios" / "score.py")]
#: folder names a rich console would read as markup, emoji, escapes or styles
NAMES = ["runs [old]", "res[/]x", "[bold]b", "[link=http:e]y[/link]", ":smile: s", r"a\[x]",
         "[/]", "[red", "x]", "ü [ü]"]


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, env=env, timeout=300)


def test_every_output_folder_name_prints_as_it_is(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: s\nduration_s: 0.01\ncontrollers: [pid]\n")
    for name in NAMES:
        out = tmp_path / name / "x"
        p = _run([*RUN, str(scenario), "--backend", "inprocess", "--no-plots", "--out",
                  str(out)], tmp_path)
        assert p.returncode == 0, (name, p.stdout, p.stderr)
        assert f"-> {out}/\n" in p.stdout, (name, p.stdout)
        assert f"summary: {out / 'summary.json'}\n" in p.stdout, (name, p.stdout)
        assert f"recording: {out / 'pid.mcap'}\n" in p.stdout, (name, p.stdout)
        again = _run([*SCORE, str(out / "pid.mcap"), "--no-plots", "--out", str(out / "re")],
                     tmp_path)
        assert again.returncode == 0 and f"summary: {out / 're' / 'summary.json'}\n" in \
            again.stdout, (name, again.stdout, again.stderr)


#: folder names with characters a terminal would not show as they are: a tab (expanded),
#: an escape sequence (a colour, a cursor move), a carriage return, a bell, a zero-width space
UNSEEN = ["a\tb", "\x1b[31mred\x1b[0m", "c\rd", "bell\x07", "zero\u200bwidth", "del\x7f"]


@pytest.mark.parametrize("name", UNSEEN)
def test_a_path_with_characters_a_terminal_hides_prints_them_escaped(tmp_path, name):
    """Every printed path shows what it is: the characters that are not printable as their
    Python escapes, on one line, in the run's lines and in an error's."""
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: s\nduration_s: 0.01\ncontrollers: [pid]\n")
    out = tmp_path / name / "x"
    shown = str(out).encode("unicode_escape").decode()  # \t, \x1b, \r, \x07, \u200b, \x7f
    p = _run([*RUN, str(scenario), "--backend", "inprocess", "--no-plots", "--out", str(out)],
             tmp_path)
    assert p.returncode == 0, (name, p.stdout, p.stderr)
    assert f"-> {shown}/\n" in p.stdout and f"summary: {shown}/summary.json\n" in p.stdout, (
        name, p.stdout)
    assert not any(c in p.stdout for c in "\t\x1b\r\x07\u200b\x7f"), p.stdout
    bad = tmp_path / name / "bad.yaml"
    bad.write_text("name: s\nduration_s: -1\n")
    p = _run([*RUN, str(bad)], tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert str(bad).encode("unicode_escape").decode() in p.stderr, p.stderr


def _things(tmp_path: Path) -> dict[str, Path]:
    """One path of every kind that is not a regular file one can read."""
    d = tmp_path / "things"
    d.mkdir()
    made = {"folder": d / "folder.yaml"}
    made["folder"].mkdir()
    os.mkfifo(d / "fifo.yaml")
    made["fifo"] = d / "fifo.yaml"
    (d / "zero.yaml").symlink_to("/dev/zero")
    made["device"] = d / "zero.yaml"
    (d / "loop.yaml").symlink_to(d / "loop.yaml")
    made["loop"] = d / "loop.yaml"
    (d / "dangling.yaml").symlink_to(d / "nowhere.yaml")
    made["dangling"] = d / "dangling.yaml"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(d / "sock.yaml"))
    made["socket"] = d / "sock.yaml"
    made["_socket"] = s                                          # kept open while used
    return made


SAYS = {"folder": "a folder", "fifo": "a named pipe (FIFO)", "device": "a character device",
        "loop": "a symbolic link loop", "dangling": "a symbolic link to nothing",
        "socket": "a socket"}


def test_a_scenario_path_that_is_not_a_file_is_named_for_what_it_is(tmp_path):
    things = _things(tmp_path)
    try:
        for kind, says in SAYS.items():
            p = _run([*RUN, str(things[kind]), "--backend", "inprocess", "--out",
                      str(tmp_path / "out")], tmp_path)
            lines = p.stderr.strip().splitlines()
            assert p.returncode == 2 and len(lines) == 1, (kind, p.stderr)
            assert says in lines[0] and str(things[kind]) in lines[0], (kind, lines)
            q = _run([*SCORE, str(things[kind]), "--out", str(tmp_path / "scored")], tmp_path)
            assert q.returncode == 2 and says in q.stderr, (kind, q.stderr)
        assert not (tmp_path / "out").exists() and not (tmp_path / "scored").exists()
    finally:
        things["_socket"].close()


@pytest.mark.parametrize("foreign", ["summary.json", "pid.mcap", "s_tracking.png",
                                     "logs/pid/notes.txt"])
def test_a_file_no_run_wrote_is_never_replaced_without_overwrite(tmp_path, foreign):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: s\nduration_s: 0.01\ncontrollers: [pid]\n")
    out = tmp_path / "mine"
    target = out / foreign
    target.parent.mkdir(parents=True)
    target.write_text("a user's own file\n")
    p = _run([*RUN, str(scenario), "--backend", "inprocess", "--no-plots", "--out", str(out)],
             tmp_path)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "--overwrite" in lines[0], p.stderr
    assert Path(foreign).parts[0] in lines[0], lines
    assert target.read_text() == "a user's own file\n"
    assert sorted(x.relative_to(out).as_posix() for x in out.rglob("*") if x.is_file()) == [
        foreign], "the refused run left something"
    # its own earlier output is replaced as before, and --overwrite replaces the user's
    p = _run([*RUN, str(scenario), "--backend", "inprocess", "--no-plots", "--out", str(out),
              "--overwrite"], tmp_path)
    assert p.returncode == 0, p.stderr
    assert json.loads((out / "summary.json").read_text())["scenario"] == "s"
    p = _run([*RUN, str(scenario), "--backend", "inprocess", "--no-plots", "--out", str(out)],
             tmp_path)
    assert p.returncode == 0, p.stderr
