"""Scenario files: strict YAML -> frozen dataclasses, resolved once (defaults and random draws).

An unknown key, a wrong type or an out-of-range value is one :class:`ScenarioError` naming the
file, the key path and the problem. The resolved scenario is what runs and what is recorded.
"""
from __future__ import annotations

import dataclasses
import errno
import math
import os
import re
import stat
import tempfile
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from fault_injector_node.faults import STAGES, FaultConfig, JointFaults
from fault_injector_node.sensors import SENSOR_STAGES, JointSensor, SensorConfig
from ppc_controller_node.laws import PAPER_LAWS, check_law, gains_class, label, make_gains
from ppc_controller_node.ppc import PpcGains
from ppc_controller_node.trajectory import by_name
from graph_common import schema
from puma_sim_node import plant
from graph_common import conventions
from graph_common.conventions import period_ns
from puma_sim_node.parameters import constants_from_mapping
from ppc_controller_node.laws import check_made
from ppc_controller_node.plugin import LawError

SCENARIO_DIR = Path(__file__).resolve().parent

#: A scenario's name: it names the output folder and the figure files.
NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")
#: A ROS 2 topic name without substitutions: tokens of letters, digits and '_' (not starting
#: with a digit) between '/'s, absolute or relative.
TOPIC_NAME = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
#: The topics of the run's graph, which no forwarded command may take.
GRAPH_TOPICS = frozenset({*conventions.TOPIC_WRITERS, conventions.TOPIC_PARAMETER_EVENTS,
                          conventions.TOPIC_ROSOUT, conventions.TOPIC_TF,
                          conventions.TOPIC_TF_STATIC})
#: Bounds on one run, refused above unless allowed (``--allow-large``): samples per controller
#: (an hour and a bit at 5 kHz: the disk its recording needs is checked before anything starts;
#: scoring's memory does not grow with a run) and plant steps (substeps x samples).
MAX_SAMPLES = 20_000_000
#: What a recording takes on disk per sample [bytes], at most, for the disk check: more than
#: any shipped scenario's laws record (tested; noisy sensors compress least).
BYTES_PER_SAMPLE = 400
MAX_STEPS = 50_000_000
MAX_SUBSTEPS = 1000
MAX_WATCHDOG_S = 3600.0
#: Largest scenario file read [bytes]: scenario files are a few hundred bytes.
MAX_FILE_BYTES = 1 << 20


#: The longest run [s] a stamp can tell: the run's clock counts int64 nanoseconds.
MAX_DURATION_S = schema.INT64_MAX * 1e-9


class ScenarioError(schema.SchemaError):
    """A refused scenario file; str() is the complete user-facing message."""


@dataclass(frozen=True)
class PlantSection:
    substeps: int = 1                  # RK4 substeps per control period
    friction: bool = True              # the paper's F(qd) + tau_d
    max_speed_rad_s: float = 1000.0    # divergence bound


@dataclass(frozen=True)
class Bound:
    """The scenario's prescribed performance bound, the yardstick every controller of the
    scenario is scored against: ``‖e1(t)‖ < gamma1`` for every ``t >= settling_time_s`` (the
    paper's PPB, Theorem 1 (ii)). The PC's own Ts and gamma1 default to it."""

    settling_time_s: float = PpcGains.settling_time_s   # Ts [s], the paper's (its PC's)
    gamma1: float = PpcGains.gamma1                     # [rad], the paper's

    def as_dict(self) -> dict[str, float]:
        return {"settling_time_s": self.settling_time_s, "gamma1": self.gamma1}


#: The gains of a law that are designed from the bound: they default to the scenario's
#: :class:`Bound` unless the scenario's ``gains`` give them.
BOUND_GAINS = ("settling_time_s", "gamma1")


@dataclass(frozen=True)
class InitialSection:
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [rad]
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [rad/s]


def _stage_section(stages: dict[str, type], stage: str) -> type:
    """The scenario section of a per-joint stage: the fields of its core dataclass (in
    ``stages``: :data:`fault_injector_node.faults.STAGES` or
    :data:`fault_injector_node.sensors.SENSOR_STAGES`), with their defaults, but ``joint``,
    which the file's layout gives."""
    cls = stages[stage]
    hints = typing.get_type_hints(cls)
    return dataclasses.make_dataclass(
        f"{stage.title()}Section",
        [(f.name, hints[f.name]) if f.default is dataclasses.MISSING else
         (f.name, hints[f.name], field(default=f.default))
         for f in dataclasses.fields(cls) if f.name != "joint"], frozen=True)


def _joint_section(name: str, stages: dict[str, type]) -> type:
    """One joint's stages in a scenario file, each optional, each with exactly the fields of
    its core dataclass."""
    return dataclasses.make_dataclass(
        name, [(stage, _stage_section(stages, stage) | None, field(default=None))
               for stage in stages], frozen=True)


#: One joint's actuator faults: ``effectiveness``, ``bias``, ``backlash``, ``reversal``.
JointFaultSection = _joint_section("JointFaultSection", STAGES)
#: One joint's sensor faults: ``noise``, ``quantization``, ``stuck``, ``delay``, ``dropout``.
JointSensorSection = _joint_section("JointSensorSection", SENSOR_STAGES)


@dataclass(frozen=True)
class FaultSection:
    joint_1: JointFaultSection = JointFaultSection()
    joint_2: JointFaultSection = JointFaultSection()
    joint_3: JointFaultSection = JointFaultSection()


@dataclass(frozen=True)
class SensorFaultSection:
    seed: int | None = None            # None: the scenario's seed
    joint_1: JointSensorSection = JointSensorSection()
    joint_2: JointSensorSection = JointSensorSection()
    joint_3: JointSensorSection = JointSensorSection()


@dataclass(frozen=True)
class UncertaintySection:
    time_s: float = 10.0               # from when the drawn constants apply [s]
    scale: float = 1.0                 # std = scale x published tolerance
    seed: int | None = None            # None: the scenario's seed
    gravity: bool = False              # draw the gravity constants too (not in the paper)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str = ""
    duration_s: float = 60.0
    control_rate_hz: float = 5000.0
    plant: PlantSection = PlantSection()
    initial: InitialSection = InitialSection()
    trajectory: str = "slow"
    bound: Bound = Bound()
    controllers: tuple[str, ...] = PAPER_LAWS
    gains: dict[str, dict[str, object]] = field(default_factory=dict)
    faults: FaultSection = FaultSection()
    sensor_faults: SensorFaultSection = SensorFaultSection()
    inertia_uncertainty: UncertaintySection | None = None
    seed: int = 0
    output_dir: str = ""               # "" -> runs/<name>
    watchdog_timeout_s: float = 10.0
    #: also publish u as std_msgs/Float64MultiArray here ("" = off): the input of a
    #: ros2_control forward_command_controller (msgs_conventions.md, Topics)
    forward_command_topic: str = ""
    notes: str = ""                    # what was chosen where the paper is silent, and why


# ----------------------------------------------------------------------------- typed loading
def _build(cls: type, data: dict, path: str) -> object:
    try:
        return schema.from_dict(cls, data, path)
    except schema.SchemaError as err:
        raise ScenarioError(str(err)) from None


def _check_ranges(s: Scenario) -> None:
    def need(ok: bool, path: str, problem: str) -> None:
        if not ok:
            raise ScenarioError(f"{path}: {problem}")

    need(bool(NAME.fullmatch(s.name)), "name", f"must be 1-64 letters, digits, '_', '.' or "
         f"'-' (it names the output folder and the figures), got {schema.show(s.name)}")
    need(math.isfinite(s.duration_s) and s.duration_s > 0, "duration_s",
         f"must be finite and > 0, got {s.duration_s}")
    need(0 <= s.seed <= schema.INT64_MAX, "seed", f"must be in [0, 2**63), got {s.seed}")
    need(s.plant.substeps <= MAX_SUBSTEPS, "plant.substeps",
         f"must be <= {MAX_SUBSTEPS}, got {s.plant.substeps}")
    need(s.watchdog_timeout_s <= MAX_WATCHDOG_S, "watchdog_timeout_s",
         f"must be <= {MAX_WATCHDOG_S:g} s, got {s.watchdog_timeout_s:g}")
    try:
        h_ns = period_ns(s.control_rate_hz)
    except ValueError as err:
        raise ScenarioError(f"control_rate_hz: {err}") from None
    need(s.duration_s * 1e9 / h_ns >= 0.5, "duration_s",
         f"{s.duration_s:g} s at {s.control_rate_hz:g} Hz is no whole sample; a run needs at "
         f"least one sample period ({h_ns * 1e-9:g} s)")
    need(s.plant.substeps >= 1, "plant.substeps", f"must be >= 1, got {s.plant.substeps}")
    need(s.plant.max_speed_rad_s > 0, "plant.max_speed_rad_s", "must be > 0")
    for key, value in s.bound.as_dict().items():
        need(math.isfinite(value) and value > 0, f"bound.{key}",
             f"must be finite and > 0, got {value}")
    need(s.watchdog_timeout_s > 0, "watchdog_timeout_s", "must be > 0")
    fwd = s.forward_command_topic
    need(not fwd or bool(TOPIC_NAME.fullmatch(fwd)), "forward_command_topic",
         f"must be a ROS topic name (letters, digits and '_' between '/'s, e.g. "
         f"/forward_effort_controller/commands) or empty, got {schema.show(fwd)}")
    need(("/" + fwd.lstrip("/")) not in GRAPH_TOPICS, "forward_command_topic",
         f"{fwd} is a topic of the run's graph; name the forward command controller's input")
    try:
        by_name(s.trajectory)
    except ValueError as err:
        raise ScenarioError(f"trajectory: {err}") from None
    need(len(s.controllers) > 0, "controllers", "must list at least one controller")
    for i, c in enumerate(s.controllers):
        problem = _law_problem(c)
        need(problem is None, f"controllers[{i}]", f"unknown controller {c!r}: {problem}")
    need(len(set(s.controllers)) == len(s.controllers), "controllers", "lists a controller twice")
    by_label: dict[str, list[str]] = {}
    for c in s.controllers:
        by_label.setdefault(label(c), []).append(c)
    same = next((cs for cs in by_label.values() if len(cs) > 1), None)
    need(same is None, "controllers", "" if same is None else (
        f"{' and '.join(same)} share the label {label(same[0])!r}, so the tables and figures "
        "could not tell them apart: give a plug-in law a label of its own (its class's "
        "`label`)"))
    for law, overrides in s.gains.items():
        problem = _law_problem(law)
        need(problem is None, f"gains.{law}", f"unknown controller: {problem}")
        need(isinstance(overrides, dict), f"gains.{law}", "expected a mapping of gain: value")
        try:
            make_gains(law, overrides, f"gains.{law}")
        except ValueError as err:
            raise ScenarioError(str(err)) from None
    for where, section, stages in (("faults", s.faults, STAGES),
                                   ("sensor_faults", s.sensor_faults, SENSOR_STAGES)):
        _joint_stages(where, section, stages)
    seed = s.sensor_faults.seed
    need(seed is None or 0 <= seed <= schema.INT64_MAX, "sensor_faults.seed",
         f"must be in [0, 2**63), got {seed}")
    u = s.inertia_uncertainty
    if u is not None:
        need(u.scale >= 0, "inertia_uncertainty.scale", f"must be >= 0, got {u.scale}")
        need(u.time_s >= 0, "inertia_uncertainty.time_s", f"must be >= 0, got {u.time_s}")
        need(u.seed is None or 0 <= u.seed <= schema.INT64_MAX, "inertia_uncertainty.seed",
             f"must be in [0, 2**63), got {u.seed}")


def _joint_stages(where: str, section: object, stages: dict[str, type]) -> list[list]:
    """Per joint, the core objects of a faults section's stages (None = off); a stage its
    core dataclass refuses is a ScenarioError naming ``<where>.joint_<i>.<stage>``."""
    rows = []
    for j in (1, 2, 3):
        row = []
        for key, cls in stages.items():
            sec = getattr(getattr(section, f"joint_{j}"), key)
            try:
                row.append(None if sec is None else cls(**dataclasses.asdict(sec), joint=j))
            except ValueError as err:
                raise ScenarioError(f"{where}.joint_{j}.{key}: {err}") from None
        rows.append(row)
    return rows


def _law_problem(name: str) -> str | None:
    """Why ``name`` is not a control law (None if it is one: built-in or plug-in)."""
    try:
        check_law(name)
    except ValueError as err:
        return str(err).split(": ", 1)[-1]
    return None


def _check_size(s: Scenario, allow_large: bool) -> None:
    """The stated bound on a run's size (its recording and its time), unless allowed."""
    n = s.duration_s * s.control_rate_hz
    steps = n * s.plant.substeps
    if n > MAX_SAMPLES and not allow_large:
        raise ScenarioError(f"duration_s: {s.duration_s:g} s at {s.control_rate_hz:g} Hz is "
                            f"{n:.3g} samples per run, above the bound of {MAX_SAMPLES:.3g} "
                            f"(about {MAX_SAMPLES * BYTES_PER_SAMPLE / 1e9:.1f} GB of recording "
                            f"per controller); --allow-large runs it anyway")
    if s.duration_s >= MAX_DURATION_S:                # with --allow-large too
        raise ScenarioError(f"duration_s: {s.duration_s:g} s is beyond what the run's clock "
                            f"can tell (int64 nanoseconds, {MAX_DURATION_S:.3g} s)")
    if steps > MAX_STEPS and not allow_large:
        raise ScenarioError(f"plant.substeps: {s.plant.substeps} substeps x {n:.3g} samples is "
                            f"{steps:.3g} plant steps per run, above the bound of "
                            f"{MAX_STEPS:.3g}; --allow-large runs it anyway")


def ends_before_ts(duration_s: float | None, bounds: dict[str, Bound]) -> str | None:
    """Why ``--duration`` ``duration_s`` [s] (None: the scenarios' own horizons) cannot serve
    a command that judges runs of the scenarios of ``bounds`` (name -> its :class:`Bound`) by
    ‖e1‖ after Ts, in one line, or None: it ends a run at or before its scenario's settling
    time Ts, which such a run never reaches (its bound columns are n/a, not "lost")."""
    if duration_s is None or not bounds:
        return None
    for name, b in bounds.items():
        if duration_s <= b.settling_time_s:
            longest = max(x.settling_time_s for x in bounds.values())
            return (f"--duration {duration_s:g}: the runs of scenario '{name}' would end "
                    f"before its settling time Ts = {b.settling_time_s:g} s, and they are "
                    f"judged by ‖e1‖ after Ts: give more than {longest:g} s")
    return None


def folder_problem(folder: str | Path) -> str | None:
    """Why ``folder`` cannot be made and written, in one line (None: it can); nothing is
    created to find that out."""
    path = Path(folder)
    for part in path.parts:
        need_len = len(part.encode(errors="surrogateescape"))
        if need_len > 255:
            return f"a path component is {need_len} bytes long, at most 255: {schema.show(part)}"
    if path.exists() and not path.is_dir():
        return f"{folder} exists and is not a folder"
    base = path.absolute()
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        return f"{base} is not a folder, so {folder} cannot be made"
    try:
        tempfile.TemporaryDirectory(dir=base, prefix=".puma-ppc-probe-").cleanup()
    except OSError as err:
        return f"cannot write in {base}: {err.strerror}"
    return None


def _check_output(folder: str) -> None:
    """The output folder can be made and written (:func:`folder_problem`)."""
    problem = folder_problem(folder)
    if problem:
        raise ScenarioError(f"output_dir: {problem}")


def not_a_file(path: Path) -> str | None:
    """What ``path`` is when it is not a regular file one can read ("a folder", "a named
    pipe (FIFO)", "a device", "a symbolic link loop", ...), None when it is one; "no such
    file" when nothing is there."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            return f"a symbolic link to nothing ({os.readlink(path)})"
        return "no such file"
    except OSError as err:
        if err.errno == errno.ELOOP:
            return "a symbolic link loop"
        return f"not readable ({err.strerror})"
    mode = st.st_mode
    for test, what in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return what + (f" (a link to {os.path.realpath(path)})" if os.path.islink(path)
                           else "")
    if not stat.S_ISREG(mode):
        return "not a regular file"
    if not os.access(path, os.R_OK):
        return "not readable (permission denied)"
    return None


def find_scenario(arg: str) -> Path:
    """A path, or a name (with or without .yaml) in ``scenarios/``; ScenarioError saying
    what the path is when something is there but not a scenario file (a folder, a FIFO, a
    device, a link loop)."""
    p = Path(arg)
    candidates = (p, SCENARIO_DIR / p, SCENARIO_DIR / f"{arg}.yaml")
    found = [(c, not_a_file(c)) for c in candidates]
    for candidate, what in found:
        if what is None:
            return candidate
    for candidate, what in found:
        if what != "no such file":
            raise ScenarioError(f"{candidate}: {what}, not a scenario file")
    raise ScenarioError(f"{arg}: no such scenario file (looked in . and {SCENARIO_DIR})")


class _StrictLoader(yaml.SafeLoader):
    """Safe YAML that refuses a key given twice in one mapping (PyYAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                twice = key in seen
                seen.add(key)
            except TypeError:
                raise yaml.constructor.ConstructorError(
                    None, None, f"a key that is not a plain value ({schema.show(key)})",
                    key_node.start_mark) from None
            if twice:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {schema.show(key)} is given twice", key_node.start_mark)
        return super().construct_mapping(node, deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                              _StrictLoader.construct_mapping)
# YAML 1.1 (PyYAML) reads 1e12 as a string; YAML 1.2 and every user read it as a number
_StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                                    list("-+0123456789"))


def read_yaml(path: Path) -> object:
    """The YAML document of ``path``, or ScenarioError saying why not in one line."""
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read: {err.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: larger than {MAX_FILE_BYTES} bytes; not a scenario file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset "
                            f"{err.start})") from None
    if "\x00" in text:
        raise ScenarioError(f"{path}: contains a NUL byte; not a scenario file")
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as err:
        where = getattr(err, "problem_mark", None)
        at = f" (line {where.line + 1}, column {where.column + 1})" if where else ""
        what = getattr(err, "problem", None) or str(err)
        raise ScenarioError(f"{path}: cannot read YAML{at}: {what}".replace("\n", " ")) from None
    except (RecursionError, MemoryError):
        raise ScenarioError(f"{path}: cannot read YAML: nested too deeply") from None


def load_scenario(path: str | Path) -> Scenario:
    """Parse and check a scenario file; every problem is a ScenarioError naming file and key."""
    path = Path(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: the top level must be a mapping of keys")
    try:
        s = _build(Scenario, data, "")
        _check_ranges(s)  # type: ignore[arg-type]
    except ScenarioError as err:
        raise ScenarioError(f"{path}: {err}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: nested too deeply") from None
    return s  # type: ignore[return-value]


# ----------------------------------------------------------------------------- resolution
@dataclass(frozen=True)
class InertialDraw:
    """How scenario 5's constants were drawn (the constants and their switch time are in
    :attr:`Resolved.plant`): the tolerance scale and the seed."""

    scale: float
    seed: int
    gravity: bool = False


@dataclass(frozen=True)
class Resolved:
    """A scenario as it runs: overrides applied, every default filled in, the inertial draw
    made (once). Its fields are the cores' own types: the plant's :class:`plant.PlantConfig`
    with the drawn constants, the injector's :class:`FaultConfig`, each law's gains dataclass,
    the initial :class:`plant.PlantState`. :meth:`record` is what a recording carries;
    :meth:`from_record` reads it back."""

    name: str
    description: str
    duration_s: float
    control_rate_hz: float
    plant: plant.PlantConfig
    max_speed_rad_s: float
    initial: plant.PlantState
    trajectory: str
    bound: Bound                       # every controller's yardstick
    controllers: tuple[str, ...]
    gains: dict[str, object]           # law -> its gains dataclass (laws.LAWS)
    faults: FaultConfig
    sensors: SensorConfig
    inertia_draw: InertialDraw | None
    seed: int
    output_dir: str
    watchdog_timeout_s: float
    forward_command_topic: str
    notes: str

    @property
    def period_ns(self) -> int:
        return period_ns(self.control_rate_hz)

    @property
    def samples(self) -> int:
        """Samples of one run: ``round(duration_s * control_rate_hz)`` on the integer period."""
        return int(round(self.duration_s * 1e9 / self.period_ns))

    def only(self, controller: str) -> Resolved:
        """The run of one of :attr:`controllers`."""
        if controller not in self.controllers:
            raise ValueError(f"controller {controller!r} is not one of {list(self.controllers)}")
        return dataclasses.replace(self, controllers=(controller,),
                                   gains={controller: self.gains[controller]})

    def record(self) -> dict:
        """The resolved scenario as plain data (JSON), in the scenario file's layout with every
        value filled in; a run of one controller (:meth:`only`) also names it as ``controller``."""
        def joints(config, stages: dict[str, type]) -> dict:
            return {f"joint_{j}": {stage: None if getattr(jf, stage) is None else
                                   {k: v for k, v in dataclasses.asdict(getattr(jf, stage)).items()
                                    if k != "joint"} for stage in stages}
                    for j, jf in enumerate(config.joints, start=1)}
        cfg, u = self.plant, self.inertia_draw
        doc = {
            "name": self.name, "description": self.description, "duration_s": self.duration_s,
            "control_rate_hz": self.control_rate_hz,
            "plant": {"substeps": cfg.substeps, "friction": cfg.friction,
                      "max_speed_rad_s": self.max_speed_rad_s},
            "initial": {"position": self.initial.q, "velocity": self.initial.qd},
            "trajectory": self.trajectory, "bound": self.bound.as_dict(),
            "controllers": self.controllers,
            "gains": {law: dataclasses.asdict(g) if g is not None else {}     # a gainless law
                      for law, g in self.gains.items()},
            "faults": joints(self.faults, STAGES),
            "sensor_faults": {"seed": self.sensors.seed, **joints(self.sensors, SENSOR_STAGES)},
            "inertia_uncertainty": None if u is None else {
                "time_s": cfg.uncertainty_time_s, "scale": u.scale, "seed": u.seed,
                "gravity": u.gravity,
                "drawn_constants": cfg.uncertain_params.as_dict()},  # type: ignore[union-attr]
            "seed": self.seed, "output_dir": self.output_dir,
            "watchdog_timeout_s": self.watchdog_timeout_s,
            "forward_command_topic": self.forward_command_topic, "notes": self.notes}
        if len(self.controllers) == 1:
            doc["controller"] = self.controllers[0]
        return _plain(doc)  # type: ignore[return-value]

    @classmethod
    def from_record(cls, doc: object, where: str = "record") -> Resolved:
        """The Resolved of :meth:`record`'s output, checked like a scenario file (the drawn
        constants are taken as recorded, not drawn again); ScenarioError naming the key."""
        if not isinstance(doc, dict):
            raise ScenarioError(f"{where}: expected a mapping, got {schema.show(doc)}")
        data = {k: v for k, v in doc.items() if k != "controller"}
        if "bound" not in data:       # what a recording was judged against is never guessed
            raise ScenarioError(f"{where}: bound: required key is missing (the recorded "
                                "scenario does not say what bound its runs are scored against)")
        u = data.get("inertia_uncertainty")
        drawn = None
        if isinstance(u, dict):
            u = dict(u)
            try:
                drawn = constants_from_mapping(u.pop("drawn_constants", None),
                                               "inertia_uncertainty.drawn_constants")
            except ValueError as err:
                raise ScenarioError(f"{where}: {err}") from None
            data["inertia_uncertainty"] = u
        try:
            s = _build(Scenario, data, "")
            if "controller" in doc:           # a single run's record: that run's controller
                s = dataclasses.replace(s, controllers=(doc["controller"],))  # type: ignore
            _check_ranges(s)  # type: ignore[arg-type]
            if (drawn is None) != (s.inertia_uncertainty is None):  # type: ignore[attr-defined]
                raise ScenarioError("inertia_uncertainty.drawn_constants: required key is missing")
        except ScenarioError as err:
            raise ScenarioError(f"{where}: {err}") from None
        return _resolved(s, drawn)  # type: ignore[arg-type]


def _resolved(s: Scenario, drawn: plant.PumaParams | None = None) -> Resolved:
    """The Resolved of a checked Scenario; the inertial draw is made here unless ``drawn``."""
    u = s.inertia_uncertainty
    draw = None
    if u is not None:
        draw = InertialDraw(u.scale, s.seed if u.seed is None else u.seed, u.gravity)
        if drawn is None:
            drawn = plant.draw_uncertain_params(np.random.default_rng(draw.seed), u.scale,
                                                gravity=u.gravity)
    faults = FaultConfig(tuple(JointFaults(*row) for row in
                               _joint_stages("faults", s.faults, STAGES)))  # type: ignore[arg-type]
    sf = s.sensor_faults
    sensor_config = SensorConfig(
        tuple(JointSensor(*row) for row in _joint_stages("sensor_faults", sf, SENSOR_STAGES)),
        s.seed if sf.seed is None else sf.seed)  # type: ignore[arg-type]
    return Resolved(
        name=s.name, description=s.description, duration_s=s.duration_s,
        control_rate_hz=s.control_rate_hz,
        plant=plant.PlantConfig(friction=s.plant.friction, substeps=s.plant.substeps,
                                uncertain_params=drawn,
                                uncertainty_time_s=u.time_s if u is not None else math.inf),
        max_speed_rad_s=s.plant.max_speed_rad_s,
        initial=plant.PlantState(0.0, s.initial.position, s.initial.velocity),
        trajectory=s.trajectory, bound=s.bound, controllers=s.controllers,
        gains={law: _law_gains(law, s) for law in s.controllers},
        faults=faults, sensors=sensor_config, inertia_draw=draw, seed=s.seed,
        output_dir=s.output_dir or f"runs/{s.name}", watchdog_timeout_s=s.watchdog_timeout_s,
        forward_command_topic=s.forward_command_topic, notes=s.notes)


def _law_gains(law: str, s: Scenario) -> object:
    """Law ``law``'s gains dataclass in ``s``: its overrides, with each of :data:`BOUND_GAINS`
    that its gains have and the scenario does not set taken from the scenario's bound;
    ScenarioError naming ``gains.<law>.<key>``."""
    overrides = dict(s.gains.get(law, {}))
    cls = gains_class(law)
    names = {f.name for f in dataclasses.fields(cls)} if cls is not None else set()
    for key in BOUND_GAINS:
        if key in names and key not in overrides:
            overrides[key] = getattr(s.bound, key)
    try:
        return make_gains(law, overrides, f"gains.{law}")
    except ValueError as err:
        raise ScenarioError(str(err)) from None


def resolve(s: Scenario, *, controllers: list[str] | None = None, duration_s: float | None = None,
            output_dir: str | None = None, seed: int | None = None,
            allow_large: bool = False) -> Resolved:
    """The :class:`Resolved` scenario: CLI overrides applied, every default filled in, every
    gain spelled out, the inertial draw done. This is what runs and what is recorded.
    A run above the size bound (:data:`MAX_SAMPLES`, :data:`MAX_STEPS`) is refused unless
    ``allow_large``; the output folder is checked (see :func:`_check_output`), not made."""
    if controllers is not None:
        s = dataclasses.replace(s, controllers=tuple(controllers))
    if duration_s is not None:
        s = dataclasses.replace(s, duration_s=float(duration_s))
    if seed is not None:
        s = dataclasses.replace(s, seed=int(seed))
    if output_dir is not None:
        s = dataclasses.replace(s, output_dir=output_dir)
    overridden = any(v is not None for v in (controllers, duration_s, seed))
    try:
        _check_ranges(s)
        _check_size(s, allow_large)
    except ScenarioError as err:
        raise ScenarioError(f"command line: {err}" if overridden else str(err)) from None
    r = _resolved(s)
    _check_plugins(r)
    _check_output(r.output_dir)
    return r


def _check_plugins(r: Resolved) -> None:
    """Each plug-in law of ``r`` made once with its gains: ScenarioError naming what its
    constructor raised (the built-in laws' constructors cannot fail on checked gains)."""
    for c in r.controllers:
        try:
            check_made(c, r.gains[c], r.trajectory)
        except LawError as err:
            raise ScenarioError(f"controllers: {err}") from None


def _plain(x: object) -> object:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x
