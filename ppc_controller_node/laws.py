"""Registry of the control laws: the five of the paper, and plug-in laws (:mod:`.plugin`)
named ``module:Class`` or by a short name of the entry-point group ``puma_ppc.laws`` (the
sixth shipped law, computed torque ``ctc``, is registered that way, as a user's would be).
Build any of them by name from its gains dataclass or a dict of gain overrides."""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib
import importlib.metadata
import sys
from pathlib import Path

from fault_injector_node.faults import FaultInjector
from fault_injector_node.sensors import SensorPath
from ppc_controller_node.base import (PUMA560_TORQUE_LIMITS_NM, ControlLaw, KernelLaw, SampledLaw,
                                      gains_from_dict)
from puma_sim_node import plant
from ppc_controller_node.logblf import BlfGains, LogBlf
from ppc_controller_node.pid import Pid, PidGains
from ppc_controller_node.ppc import (Ppc, PpcDeadZone, PpcDeadZoneGains, PpcGains, PpcLimited,
                                     PpcLimitedGains, PpcNoFeedforward, PpcShaped)
from ppc_controller_node.smpid import Smpid, SmpidGains
from ppc_controller_node.tanblf import TanBlf
from ppc_controller_node.trajectory import Trajectory, by_name
from graph_common.conventions import TOPIC_JOINT_STATES, TOPIC_MEASURED_STATES
from ppc_controller_node.plugin import (LawError, PluginLaw, PluginShell, check_extra,
                                        check_gains, check_label, law_frames, shown,
                                        watched_start)
from ppc_controller_node import probe

#: name -> (law class, gains dataclass); the paper's five in its table's order, PC last, then
#: the PC's variants, each a modification of the paper's law under its own name
#: (:mod:`ppc_controller_node.ppc`).
LAWS: dict[str, tuple[type, type]] = {
    "pid": (Pid, PidGains),
    "smpid": (Smpid, SmpidGains),
    "logblf": (LogBlf, BlfGains),
    "tanblf": (TanBlf, BlfGains),
    "ppc": (Ppc, PpcGains),
    "ppc_deadzone": (PpcDeadZone, PpcDeadZoneGains),
    "ppc_limited": (PpcLimited, PpcLimitedGains),
    "ppc_shaped": (PpcShaped, PpcGains),
    "ppc_no_feedforward": (PpcNoFeedforward, PpcGains),
}
#: The paper's five laws, in its Table 2's order (a scenario's default controllers).
PAPER_LAWS = ("pid", "smpid", "logblf", "tanblf", "ppc")
#: The paper's law and its named variants (the laws with the PC's diagnostics: xi, N, kappa_hat).
PC_LAWS = ("ppc", "ppc_deadzone", "ppc_limited", "ppc_shaped", "ppc_no_feedforward")

#: Labels as in the paper's Table 2; a variant's label says what it adds to the paper's PC.
LABELS = {"pid": "PID", "smpid": "SMPID", "logblf": "LogBLF", "tanblf": "TanBLF", "ppc": "PC",
          "ppc_deadzone": "PC+deadzone", "ppc_limited": "PC+limit", "ppc_shaped": "PC+shaped",
          "ppc_no_feedforward": "PC−feedforward"}
#: The entry-point group of plug-in laws (name -> "module:Class").
ENTRY_POINTS = "puma_ppc.laws"


#: Whether plug-in laws are known here through their probes (:mod:`.probe`): true in a
#: command's own process (:func:`probed`), which never imports a law's module.
_probing = False


@contextlib.contextmanager
def probed():
    """``with probed():`` plug-in laws are stand-ins asked of their probes (their modules run
    in throw-away processes, not here), and making one is refused; the probes end with it."""
    global _probing
    before, _probing = _probing, True
    try:
        yield
    finally:
        _probing = before
        if not before:
            probe.close_all()


def plugin_class(name: str) -> type:
    """The :class:`PluginLaw` subclass named ``name`` (``module:Class`` or an entry point of
    :data:`ENTRY_POINTS`), or its stand-in under :func:`probed`; ValueError saying why not, in
    one line."""
    if _probing:
        cls = probe.stand_in(name)
        if cls.Gains is not None and "__reduce__" not in vars(cls.Gains):
            # pickled (to a worker process), the stand-in's gains are the law's own there
            cls.Gains.__reduce__ = lambda g: (make_gains, (name, dataclasses.asdict(g)))
        return cls
    target = name
    if ":" not in name:
        eps = {e.name: e.value for e in importlib.metadata.entry_points(group=ENTRY_POINTS)}
        if name not in eps:
            raise ValueError(f"controller {name!r}: not one of {list(LAWS) + sorted(eps)}, "
                             "and not a module:Class")
        target = eps[name]
    module, _, attr = target.partition(":")
    try:
        with (contextlib.nullcontext() if module in sys.modules     # imported before
              else watched_start(name, f"importing its module {module!r}")):
            obj = importlib.import_module(module)
    except (Exception, SystemExit) as err:   # any failure to import the user's module is theirs
        raise ValueError(f"controller {name!r}: cannot import {module!r}: "
                         f"{type(err).__name__}: {shown(str, err)}") from None
    for part in attr.split("."):
        obj = getattr(obj, part, None)
    if not (isinstance(obj, type) and (issubclass(obj, PluginLaw) or (
            issubclass(obj, KernelLaw) and obj.kernel is not None))):
        raise ValueError(f"controller {name!r}: {target} is not a PluginLaw subclass, nor a "
                         "KernelLaw with a kernel (ppc_controller_node.plugin)")
    if issubclass(obj, PluginLaw) and obj.update is PluginLaw.update:
        raise ValueError(f"controller {name!r}: {target} has no update method of its own "
                         "(ppc_controller_node.plugin: update(t_s, dt_s, q, qd, ref))")
    try:
        if issubclass(obj, PluginLaw):
            check_extra(obj.EXTRA, target)
            check_label(obj.label, target)
        check_gains(getattr(obj, "Gains", None), target)
    except ValueError as err:
        raise ValueError(f"controller {name!r}: {err}") from None
    return obj


def check_law(name: str) -> None:
    """ValueError unless ``name`` is a law (built-in or plug-in)."""
    if name not in LAWS:
        plugin_class(name)


def gains_class(name: str) -> type | None:
    """The gains dataclass of law ``name`` (None: a plug-in law without gains)."""
    return LAWS[name][1] if name in LAWS else getattr(plugin_class(name), "Gains", None)


def label(name: str) -> str:
    """The law's name in tables and figures: the paper's label, a plug-in's ``label``."""
    if name in LABELS:
        return LABELS[name]
    try:
        cls = plugin_class(name)
        return getattr(cls, "label", "") or cls.__name__
    except ValueError:
        return name


def law_code(name: str) -> dict:
    """Which code law ``name`` is: its class, its module, the module's file and the SHA-256
    of that file (what a recording keeps of the law that ran)."""
    cls = LAWS[name][0] if name in LAWS else plugin_class(name)
    if issubclass(cls, probe.StandIn):
        return dict(cls.code)
    module = sys.modules.get(cls.__module__)
    path = getattr(module, "__file__", None)
    try:
        digest = hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else None
    except OSError:
        digest = None
    return {"law": name, "class": f"{cls.__module__}.{cls.__qualname__}", "file": path,
            "sha256": digest}


def _stages() -> dict[str, object]:
    """The functions each stage of the closed loop runs, by name: what a law's module must
    not replace (:func:`stage_changes`)."""
    return {"FaultInjector.apply": FaultInjector.apply, "SensorPath.measure": SensorPath.measure,
            "plant.step": plant.step, "plant.advance": plant.advance,
            "SampledLaw.step": SampledLaw.step, "KernelLaw.update_raw": KernelLaw.update_raw}


def stage_changes(before: dict[str, object]) -> list[str]:
    """The stages (:func:`_stages`) whose function is no longer the one of ``before`` (a
    snapshot taken by ``stage_snapshot`` before a law's module was imported)."""
    now = _stages()
    return [k for k, f in before.items() if now.get(k) is not f]


stage_snapshot = _stages


def make_gains(name: str, overrides: dict[str, object] | None = None, path: str = "") -> object:
    """The gains dataclass of law ``name`` with ``overrides`` applied; an unknown key, a wrong
    type or length, or a value out of range is a ValueError naming ``path``.key."""
    cls = gains_class(name)
    if cls is None:
        if overrides:
            raise ValueError(f"{path or name}: {name} has no gains, got {sorted(overrides)}")
        return None
    return gains_from_dict(cls, dict(overrides or {}), path)


def make_law(name: str, gains: object | dict[str, object] | None = None,
             trajectory: str | Trajectory = "slow") -> ControlLaw:
    """A ready law ``name`` (see :data:`LAWS`, or a plug-in) following ``trajectory``, with
    ``gains``: its gains dataclass, or a dict of overrides of the defaults."""
    traj = by_name(trajectory) if isinstance(trajectory, str) else trajectory
    cls = gains_class(name)
    if cls is None or not isinstance(gains, cls):
        gains = make_gains(name, gains)  # type: ignore[arg-type]
    if name in LAWS:
        return LAWS[name][0](gains, traj)
    cls = plugin_class(name)
    if issubclass(cls, probe.StandIn):
        raise RuntimeError(f"law {name} is a plug-in known through its probe here: it is made "
                           "in its own run's process (check_made asks its probe)")
    try:
        with watched_start(name, "its constructor"):
            law = cls(gains, traj)
    except (Exception, SystemExit) as err:      # the user's constructor: the law's failure
        raise LawError(f"law {name} could not be made: {type(err).__name__} in its "
                       f"constructor: {shown(str, err)}", law_frames(err.__traceback__)) \
            from None
    if not hasattr(cls, "update_raw"):          # a PluginLaw: stepped through its shell
        return PluginShell(law, name)  # type: ignore[return-value]
    return law                                  # a user's KernelLaw: compiled like a built-in


def check_made(name: str, gains: object, trajectory: str) -> None:
    """LawError unless law ``name`` can be made with ``gains`` following ``trajectory`` (a
    plug-in under :func:`probed`: asked of its probe; the built-in laws always can)."""
    if name in LAWS:
        return
    if _probing:
        probe.check_made(name, gains, trajectory)
    else:
        make_law(name, gains, trajectory)


def gain_defaults(name: str) -> dict[str, object]:
    """Field -> default of law ``name``'s gains (None for optional fields left off)."""
    cls = gains_class(name)
    if cls is None:
        return {}
    return {f.name: getattr(cls(), f.name) for f in dataclasses.fields(cls)}


#: The controller node's parameters fixed at start (all others are gains and may change).
FIXED_PARAMETERS = ("controller", "trajectory", "forward_command_topic", "state_topic",
                    "bound.gamma1", "bound.settling_time_s")


def parameter_spec(plugins: tuple[str, ...] = ()) -> dict[str, tuple[object, str]]:
    """The controller node's ROS parameters (name -> (default, description)): the law, the
    trajectory, the forward topic, and ``<law>.<gain>`` for every field of the gains of every
    built-in law and of the plug-in laws ``plugins`` (``<law>.saturate`` and
    ``<law>.torque_limits`` for the optional torque limits)."""
    spec: dict[str, tuple[object, str]] = {
        "controller": ("ppc", f"control law: one of {list(LAWS)}, or a plug-in law "
                              f"(module:Class, or a name of the {ENTRY_POINTS} entry points)"),
        "trajectory": ("slow", "desired trajectory: slow (Section 4) or fast (Appendix)"),
        "forward_command_topic": ("", "if set, also publish Float64MultiArray efforts here"),
        "state_topic": (TOPIC_JOINT_STATES, "the JointState samples answered: /joint_states, "
                        f"or {TOPIC_MEASURED_STATES} behind the injector's sensor path"),
        # the scenario's bound, carried by every diagnostics message whatever the law (the
        # paper's values, its PC's, by default; the orchestrator sets the scenario's)
        "bound.gamma1": (PpcGains.gamma1, "the scenario's bound: |e1| < gamma1 for "
                                          "t >= settling_time_s [rad]"),
        "bound.settling_time_s": (PpcGains.settling_time_s,
                                  "the scenario's bound's settling time [s]"),
    }
    for law in (*LAWS, *plugins):
        for name, default in gain_defaults(law).items():
            if name == "torque_limits":
                spec[f"{law}.saturate"] = (False, "clip |u_i| to torque_limits")
                spec[f"{law}.torque_limits"] = (list(PUMA560_TORQUE_LIMITS_NM), "[N m]")
            else:
                value = list(default) if isinstance(default, tuple) else default
                spec[f"{law}.{name}"] = (value, f"{law} gain {name}")
    return spec


def gain_parameters(law: str, gains: object) -> dict[str, object]:
    """The ROS parameters that give law ``law`` the gains dataclass ``gains``, typed as
    :func:`parameter_spec` declares them (the inverse of :func:`gain_overrides`)."""
    out: dict[str, object] = {}
    if gains is None:
        return out
    for f in dataclasses.fields(gains):  # type: ignore[arg-type]
        value = getattr(gains, f.name)
        if f.name == "torque_limits":
            out[f"{law}.saturate"] = value is not None
            out[f"{law}.torque_limits"] = [float(x) for x in (value or PUMA560_TORQUE_LIMITS_NM)]
        elif isinstance(value, tuple):
            out[f"{law}.{f.name}"] = [float(x) for x in value]
        elif isinstance(value, float):
            out[f"{law}.{f.name}"] = float(value)
        else:
            out[f"{law}.{f.name}"] = value
    return out


def gain_overrides(law: str, values: dict[str, object]) -> dict[str, object]:
    """Law ``law``'s gains from the ROS parameters ``values``; ValueError naming the parameter
    (``ppc.torque_limits: expected a list of 3 values, got 2``) if any is bad.
    ``torque_limits`` is checked whether or not ``saturate`` is on."""
    prefix = law + "."
    out = {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)}
    saturate = out.pop("saturate", None)
    make_gains(law, out, law)
    if saturate is False:
        out["torque_limits"] = None
    return out
