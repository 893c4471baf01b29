"""Every bad input is one clear line: exit 2, nothing started, nothing written.

The cases are classes of input, not examples: files that are not text or not YAML, YAML that
is hostile (alias bombs, deep nesting, huge), values of the wrong type, length or range at
every level of the schema (scenario keys, gains, faults, expressions), run sizes above the
bound, output folders that cannot be made, and command-line flags. ``run.main`` is called in
this process (a traceback fails the test); a few go through a real subprocess as well.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import importable
from scenarios import run

ROOT = Path(__file__).resolve().parents[1]

#: Nine levels of ten aliases each: 10**9 strings if anything walked it as a tree.
BOMB = "[&a0 [x, x, x, x, x, x, x, x, x, x], " + ", ".join(
    f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)) + "]"


#: (scenario text or bytes, what the one line must contain)
FILES = [
    (b"name: x\ndescription: caf\xe9\n", "not UTF-8 text"),
    (b"\x89MCAP0\r\n\x01\x00\x00\x00\xff\xfe\x00binary", "not UTF-8 text"),
    (b"name: x\n\x00\x00\x00\n", "NUL byte"),
    ("", "top level must be a mapping"),
    ("just a string", "top level must be a mapping"),
    ("name: [unbalanced\n", "cannot read YAML (line"),
    ("name: x\nname: y\n", "'name' is given twice"),
    ("name: x\ngains: {ppc: {k1: 1, k1: 2}}\n", "'k1' is given twice"),
    ("name: !!python/object/apply:os.system [ls]\n", "cannot read YAML"),
    (f"name: x\ndescription: {BOMB}\n", "description: expected a string"),
    (f"name: x\ngains: {{ppc: {{k1: {BOMB}}}}}\n", "gains.ppc.k1: expected a number"),
    (f"name: x\ngains: {{ppc: {BOMB}}}\n", "gains.ppc: expected a mapping"),
    (f"name: x\ninitial: {{position: {BOMB}}}\n", "initial.position: expected a list of 3"),
    ("name: x\nnotes: " + "[" * 50_000 + "]" * 50_000 + "\n", "nested too deeply"),
    ("name: x\nnotes: " + "a" * (1 << 21) + "\n", "larger than"),
    ("name: x\n? [1, 2]\n: 3\n", "not a plain value"),
    # types, lengths, ranges: top level
    ("name: a/b\n", "name: must be 1-64 letters"),
    ("name: " + "n" * 300 + "\n", "name: must be 1-64 letters"),
    ("name: ' '\n", "name: must be 1-64"),
    ("name: x\nduration_s: .inf\n", "duration_s: must be finite"),
    ("name: x\nduration_s: .nan\n", "duration_s: must be finite"),
    ("name: x\nduration_s: true\n", "duration_s: expected a number"),
    ("name: x\nbound: {settling_time_s: 0}\n", "bound.settling_time_s: must be finite and > 0"),
    ("name: x\nbound: {gamma1: .nan}\n", "bound.gamma1: must be finite"),
    ("name: x\nbound: {gamma1: -0.1}\n", "bound.gamma1: must be finite and > 0"),
    ("name: x\nbound: {gamma: 0.1}\n", "bound.gamma: unknown key"),
    ("name: x\nbound: 0.1\n", "bound: expected a mapping"),
    ("name: x\nduration_s: 1e12\n", "above the bound"),
    ("name: x\ncontrol_rate_hz: 1.0e+9\n", "above the bound"),
    ("name: x\nseed: -1\ninertia_uncertainty: {}\n", "seed: must be in [0, 2**63)"),
    ("name: x\nseed: 18446744073709551616\n", "seed: must fit in 64 bits"),
    ("name: x\ninertia_uncertainty: {seed: -3}\n", "inertia_uncertainty.seed: must be in"),
    ("name: x\nplant: {substeps: 99999999999999999999}\n", "plant.substeps: must fit in 64"),
    ("name: x\nplant: {substeps: 1000000000000}\n", "plant.substeps: must be <= 1000"),
    ("name: x\nplant: {substeps: 200}\n", "plant steps per run, above the bound"),
    ("name: x\nplant: {substeps: 2.5}\n", "plant.substeps: expected an integer"),
    ("name: x\nplant: {max_speed_rad_s: .inf}\n", "plant.max_speed_rad_s: must be finite"),
    ("name: x\nwatchdog_timeout_s: 1e300\n", "watchdog_timeout_s: must be <= 3600"),
    ("name: x\nforward_command_topic: 'a b'\n", "forward_command_topic: must be a ROS topic name"),
    ("name: x\nforward_command_topic: /cmd/\n", "forward_command_topic: must be a ROS topic name"),
    ("name: x\nforward_command_topic: 7\n", "forward_command_topic: expected a string"),
    ("name: x\nforward_command_topic: /effort_command\n", "/effort_command is a topic of the "
                                                          "run's graph"),
    ("name: x\nforward_command_topic: clock\n", "clock is a topic of the run's graph"),
    ("name: x\ncontrollers: ppc\n", "controllers: expected a list"),
    ("name: x\ncontrollers: []\n", "controllers: must list at least one"),
    ("name: x\ncontrollers: [ppc, 3]\n", "controllers[1]: expected a string"),
    ("name: x\ninitial: {position: [0, 0, .nan]}\n", "initial.position[2]: must be finite"),
    ("name: x\ninitial: {velocity: [0, 0, 0, 0]}\n", "initial.velocity: expected a list of 3"),
    ("name: x\ninitial: 5\n", "initial: expected a mapping"),
    # gains: every law, every kind of field
    ("name: x\ngains: {ppc: {k1: [1, 2, 3]}}\n", "gains.ppc.k1: expected a number"),
    ("name: x\ngains: {ppc: {torque_limits: [1.0, 2.0]}}\n",
     "gains.ppc.torque_limits: expected a list of 3 values, got 2"),
    ("name: x\ngains: {ppc: {torque_limits: [a, b, c]}}\n",
     "gains.ppc.torque_limits[0]: expected a number"),
    ("name: x\ngains: {ppc: {nussbaum: 3}}\n", "gains.ppc.nussbaum: expected a string"),
    ("name: x\ngains: {ppc: {shape_reference: true}}\n", "gains.ppc.shape_reference: unknown key"),
    ("name: x\ngains: {ppc_limited: {sampled_gain_limit: 0}}\n",
     "PpcLimitedGains.sampled_gain_limit must be finite and > 0"),
    ("name: x\ngains: {ppc: {xi0: .inf}}\n", "gains.ppc.xi0: must be finite"),
    ("name: x\ngains: {ppc: 5}\n", "gains.ppc: expected a mapping"),
    ("name: x\ngains: {ppc: {1: 2}}\n", "gains.ppc.1: unknown key"),
    ("name: x\ngains: {3: {}}\n", "gains: keys must be strings"),
    ("name: x\ngains: {lqr: {}}\n", "gains.lqr: unknown controller"),
    ("name: x\ngains: {pid: {kp: 5}}\n", "gains.pid.kp: expected a list"),
    ("name: x\ngains: {pid: {kp: [1, 2, -3]}}\n", "PidGains.kp must be finite and > 0"),
    ("name: x\ngains: {smpid: {boundary_layer: [1]}}\n", "gains.smpid.boundary_layer: expected"),
    ("name: x\ngains: {logblf: {k1: [1, 2]}}\n", "gains.logblf.k1: expected a number"),
    ("name: x\ngains: {tanblf: {nope: 1}}\n", "gains.tanblf.nope: unknown key"),
    # faults and expressions
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: 7}}}\n",
     "faults.joint_1.bias.expression: expected a string"),
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: '" + "1+" * 600 + "1'}}}\n",
     "at most 1000 are accepted"),
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: '" + "-" * 120 + "1'}}}\n",
     "nested too deeply"),
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: '" + "(" * 300 + "1"
     + ")" * 300 + "'}}}\n", "too many nested parentheses"),
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: '9" + "9" * 5000 + "'}}}\n",
     "at most 1000"),
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: 'q1.real'}}}\n",
     "is not allowed"),
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: '1" + "0" * 400 + " * q1'}}}\n",
     "beyond the range of a double"),
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: 'q1 + 1e400'}}}\n",
     "the literal 1e400 is beyond the range of a double"),
    ("name: x\nduration_s: 0.00001\n", "duration_s: 1e-05 s at 5000 Hz is no whole sample"),
    ("name: x\nduration_s: 0.001\ncontrol_rate_hz: 100\n", "is no whole sample"),
    ("name: x\nfaults: {joint_2: {effectiveness: {start_s: .nan, b: 0.1, a: 1}}}\n",
     "faults.joint_2.effectiveness.start_s: must be finite"),
    ("name: x\nfaults: {joint_3: {backlash: [1, 2, 3]}}\n", "faults.joint_3.backlash: expected"),
]


@pytest.fixture(autouse=True)
def _nothing_may_start(monkeypatch):
    """A case that is wrongly accepted fails here at once instead of running a scenario."""
    def started(*_, **__):
        raise AssertionError("the input was accepted and a run was started")
    monkeypatch.setattr(run, "run_all", started)
    monkeypatch.setattr(run, "domains", started)


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:                 # a name too long to ask about was never made
        return False


def _refused(argv: list[str], capsys, out: Path) -> str:
    existed = _exists(out)
    try:
        code = run.main(argv)
    except SystemExit as exit_:                     # argparse's own refusals
        code = exit_.code
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert code == 2, captured.out + captured.err
    assert captured.out == "" and len(lines) == 1, captured.out + captured.err
    assert lines[0].startswith("error: ") and "Traceback" not in captured.err
    assert _exists(out) == existed, "an output folder was made for a refused input"
    return lines[0]


@pytest.mark.parametrize("content, expected", FILES,
                         ids=[f"file{i}" for i in range(len(FILES))])
def test_a_broken_scenario_file_is_one_line_and_starts_nothing(tmp_path, capsys, content,
                                                               expected):
    f = tmp_path / "broken.yaml"
    out = tmp_path / "out"
    if isinstance(content, bytes):
        f.write_bytes(content)
    else:
        f.write_text(content)
    line = _refused([str(f), "--out", str(out)], capsys, out)
    assert expected in line, line
    assert str(f) in line


GOOD = "name: good\nduration_s: 0.01\ncontrollers: [pid, ppc]\n"


@pytest.mark.parametrize("flags, expected", [
    (["--duration", "inf"], "duration_s: must be finite"),
    (["--duration", "nan"], "duration_s: must be finite"),
    (["--duration", "-1"], "duration_s: must be finite and > 0"),
    (["--duration", "ten"], "--duration: invalid float value"),
    (["--duration", "1e9"], "above the bound"),
    (["--seed=-5"], "seed: must be in [0, 2**63)"),
    (["--seed", "99999999999999999999"], "seed: must be in"),
    (["--seed", "1.5"], "--seed: invalid int value"),
    (["--controllers", "lqr"], "controller 'lqr': not one of"),
    (["--controllers", ","], "no controller named"),
    (["--controllers", "pid,no_such_module:Law"], "cannot import 'no_such_module': "
                                                  "ModuleNotFoundError"),
    (["--controllers", "os:path"], "os:path is not a PluginLaw subclass"),
    (["--duration", "1e-5"], "is no whole sample"),
    (["--duration", "4e-324"], "is no whole sample"),
    (["--rtf", "1e-300"], "beyond half the watchdog"),
    (["--rtf", "1e-5"], "the slowest pace this scenario allows is --rtf 4e-05"),
    (["--jobs", "0"], "--jobs: must be between 1 and 64"),
    (["--jobs", "-3"], "--jobs: must be between 1 and 64"),
    (["--jobs", "two"], "--jobs: expected a whole number"),
    (["--rtf", "0"], "--rtf: must be > 0"),
    (["--rtf", "inf"], "--rtf: must be > 0"),
    (["--rtf", "nan"], "--rtf: must be > 0"),
    (["--rtf", "fast"], "--rtf: expected a number"),
    (["--live", "0"], "--live: must be between 1 and 65535"),
    (["--live", "70000"], "--live: must be between 1 and 65535"),
    (["--live", "web"], "--live: expected a port number"),
    (["--domain", "233"], "--domain: must be between 0 and 232"),
    (["--domain", "-1"], "--domain: must be between 0 and 232"),
    (["--domain", "mine"], "--domain: expected a ROS domain id"),
    (["--backend", "ros1"], "--backend: invalid choice"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_a_bad_flag_is_one_line_and_starts_nothing(tmp_path, capsys, flags, expected):
    f = tmp_path / "good.yaml"
    f.write_text(GOOD)
    out = tmp_path / "out"
    line = _refused([str(f), "--out", str(out), *flags], capsys, out)
    assert expected in line, line


_UNMAKEABLE = """
from ppc_controller_node.plugin import PluginLaw

class Pd(PluginLaw):
    def update(self, t_s, dt_s, q, qd, ref):
        return (0.0, 0.0, 0.0), {}

class FailsToStart(Pd):
    def __init__(self, gains, trajectory):
        raise RuntimeError("no model file")

class ExitsAtStart(Pd):
    def __init__(self, gains, trajectory):
        raise SystemExit(3)

class ExtraNumber(Pd):
    EXTRA = 5

class ExtraString(Pd):
    EXTRA = "abc"

class ExtraFive(Pd):
    EXTRA = ("a", "b", "c", "d", "e")

class ExtraTwice(Pd):
    EXTRA = ("a", "a")

class ExtraEmpty(Pd):
    EXTRA = ("",)

class LabelNumber(Pd):
    label = 5

class LabelTwoLines(Pd):
    label = "P\\nD"

class LabelLong(Pd):
    label = "x" * 33

class GainsNotADataclass(Pd):
    Gains = dict

from dataclasses import dataclass, field

@dataclass(frozen=True)
class MapGains:
    table: dict = field(default_factory=dict)

class GainsOfNoParameterType(Pd):
    Gains = MapGains

@dataclass(frozen=True)
class BareTupleGains:
    k: tuple = (1.0, 2.0, 3.0)

class GainsOfABareTuple(Pd):
    Gains = BareTupleGains

@dataclass(frozen=True)
class NanGains:
    k: float = float("nan")

class GainsDefaultNotFinite(Pd):
    Gains = NanGains
"""


@pytest.mark.parametrize("law, expected", [
    ("FailsToStart", "law {m}:FailsToStart could not be made: RuntimeError in its "
                     "constructor: no model file"),
    ("ExitsAtStart", "law {m}:ExitsAtStart could not be made: SystemExit in its constructor: 3"),
    ("ExtraNumber", "{m}:ExtraNumber.EXTRA: a tuple of names (strings), got 5"),
    ("ExtraString", "{m}:ExtraString.EXTRA: a tuple of names (strings), got 'abc'"),
    ("ExtraFive", "{m}:ExtraFive.EXTRA: at most 4 diagnostics, got 5"),
    ("ExtraTwice", "{m}:ExtraTwice.EXTRA: names twice in ('a', 'a')"),
    ("ExtraEmpty", "{m}:ExtraEmpty.EXTRA: a tuple of names (strings), got ('',)"),
    ("LabelNumber", "{m}:LabelNumber.label: one line of at most 32 printable characters, got 5"),
    ("LabelTwoLines", "{m}:LabelTwoLines.label: one line of at most 32 printable characters"),
    ("LabelLong", "{m}:LabelLong.label: one line of at most 32 printable characters"),
    ("GainsNotADataclass", "{m}:GainsNotADataclass.Gains: a dataclass of the law's gains, or "
                           "None; got <class 'dict'>"),
    ("GainsOfNoParameterType", "{m}:GainsOfNoParameterType.Gains.table: <class 'dict'> is not "
                               "a ROS parameter type"),
    ("GainsOfABareTuple", "{m}:GainsOfABareTuple.Gains.k: <class 'tuple'> is not a ROS "
                          "parameter type: annotate it float, int, bool, str or "
                          "tuple[float, ...]"),
    ("GainsDefaultNotFinite", "{m}:GainsDefaultNotFinite.Gains.k: must be finite, got nan"),
    (None, "cannot import '{m}': SystemExit: 4"),
    ("", "cannot import '{m}': ZeroDivisionError: division by zero"),
])
def test_a_plug_in_law_that_cannot_be_made_is_one_line_and_starts_nothing(
        tmp_path, capsys, monkeypatch, law, expected):
    """Its constructor raises or exits, its EXTRA is not up to four distinct names, its label
    not one short line, its Gains not a dataclass of ROS parameter types with valid defaults,
    its module exits or fails on import: refused at its name, before any run."""
    module = f"unmakeable_{tmp_path.name.replace('-', '_')}"
    body = {None: "raise SystemExit(4)\n", "": "1 / 0\n"}.get(law, _UNMAKEABLE)
    (tmp_path / f"{module}.py").write_text(body)
    importable(monkeypatch, tmp_path)
    f = tmp_path / "good.yaml"
    f.write_text(GOOD)
    out = tmp_path / "out"
    line = _refused([str(f), "--out", str(out), "--controllers", f"{module}:{law or 'Pd'}"],
                    capsys, out)
    assert expected.format(m=module) in line, line


def test_output_folders_that_cannot_be_made_are_refused(tmp_path, capsys):
    f = tmp_path / "good.yaml"
    f.write_text(GOOD)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    cases = [
        (a_file, "exists and is not a folder"),
        (a_file / "below", "is not a folder, so"),
        (tmp_path / ("x" * 300), "at most 255"),
    ]
    if Path("/proc/self").is_dir():
        cases.append((Path("/proc/self/new_folder"), "cannot write in"))
    for out, expected in cases:
        line = _refused([str(f), "--out", str(out)], capsys, out)
        assert expected in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "good.yaml"]


def test_a_scenario_path_that_is_not_a_file(tmp_path, capsys):
    _refused([str(tmp_path)], capsys, tmp_path / "out")
    _refused([str(tmp_path / "missing.yaml")], capsys, tmp_path / "out")


def test_a_size_above_the_bound_runs_when_allowed(tmp_path):
    """--allow-large lifts the bound (resolved here, not run: the bound is what is tested)."""
    from scenarios.config import load_scenario, resolve
    f = tmp_path / "large.yaml"
    f.write_text("name: large\nduration_s: 1000\n")
    r = resolve(load_scenario(f), output_dir=str(tmp_path / "out"), allow_large=True)
    assert r.duration_s == 1000.0 and r.samples == 5_000_000
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("content", [b"\xff\xfe\x00\x01", b"name: x\nduration_s: .inf\n"])
def test_the_real_command_refuses_in_one_line(tmp_path, content):
    f = tmp_path / "bad.yaml"
    f.write_bytes(content)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(ROOT / "scenarios/run.py"), str(f), "--out",
                        str(out)], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "COLUMNS": "60"})
    assert p.returncode == 2 and p.stdout == "", p.stdout + p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr, p.stderr
    assert not out.exists()


def _number_keys(cls, prefix: str = ""):
    """The dotted key of every float field of a scenario file (sections, joints, stages)."""
    import dataclasses
    import typing
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        inner = [a for a in typing.get_args(kind) if a is not type(None)]
        if kind is float:
            yield prefix + f.name
        elif dataclasses.is_dataclass(kind) or (inner and dataclasses.is_dataclass(inner[0])):
            yield from _number_keys(kind if dataclasses.is_dataclass(kind) else inner[0],
                                    f"{prefix}{f.name}.")


def test_every_number_of_a_scenario_at_the_float_extremes_is_resolved_or_refused(tmp_path):
    """Each float key of a scenario file (found from the schema, not listed), set to a huge,
    a tiny or a huge negative value, either resolves into a run with a whole sample count or
    is refused naming its key: never another exception (an overflow in the sample count)."""
    import yaml

    from scenarios.config import Scenario, ScenarioError, load_scenario, resolve
    keys = list(_number_keys(Scenario))
    assert {"duration_s", "control_rate_hz", "bound.gamma1",
            "faults.joint_2.effectiveness.b"} <= set(keys) and len(keys) > 30
    f = tmp_path / "s.yaml"
    for key in keys:
        for value in (1e300, -1e300, 1e-300, 1e19):
            doc = {"name": "x", "duration_s": 0.01}
            section = doc
            for part in key.split(".")[:-1]:
                section = section.setdefault(part, {})
            section[key.split(".")[-1]] = value
            f.write_text(yaml.safe_dump(doc))
            try:
                r = resolve(load_scenario(f))
            except ScenarioError as err:
                assert key.split(".")[0] in str(err), (key, value, str(err))  # its section
                continue
            assert isinstance(r.samples, int) and r.samples >= 1, (key, value)
