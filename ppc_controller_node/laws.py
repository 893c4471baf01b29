"""Registry of the five control laws: build any of them by name from a dict of gain overrides."""
from __future__ import annotations

import dataclasses

from ppc_controller_node.base import PUMA560_TORQUE_LIMITS_NM, ControlLaw, gains_from_dict
from ppc_controller_node.logblf import BlfGains, LogBlf
from ppc_controller_node.pid import Pid, PidGains
from ppc_controller_node.ppc import Ppc, PpcGains
from ppc_controller_node.smpid import Smpid, SmpidGains
from ppc_controller_node.tanblf import TanBlf
from ppc_controller_node.trajectory import Trajectory, by_name

#: name -> (law class, gains dataclass); the order is the paper's table order, PC last.
LAWS: dict[str, tuple[type, type]] = {
    "pid": (Pid, PidGains),
    "smpid": (Smpid, SmpidGains),
    "logblf": (LogBlf, BlfGains),
    "tanblf": (TanBlf, BlfGains),
    "ppc": (Ppc, PpcGains),
}

#: Labels as in the paper's Table 2.
LABELS = {"pid": "PID", "smpid": "SMPID", "logblf": "LogBLF", "tanblf": "TanBLF", "ppc": "PC"}


def make_gains(name: str, overrides: dict[str, object] | None = None, path: str = "") -> object:
    """The gains dataclass of law ``name`` with ``overrides`` applied; an unknown key, a wrong
    type or length, or a value out of range is a ValueError naming ``path``.key."""
    if name not in LAWS:
        raise ValueError(f"controller must be one of {list(LAWS)}, got {name!r}")
    return gains_from_dict(LAWS[name][1], dict(overrides or {}), path)


def make_law(name: str, gains: object | dict[str, object] | None = None,
             trajectory: str | Trajectory = "slow") -> ControlLaw:
    """A ready law ``name`` (see :data:`LAWS`) following ``trajectory``, with ``gains``: its
    gains dataclass, or a dict of overrides of the defaults."""
    traj = by_name(trajectory) if isinstance(trajectory, str) else trajectory
    if not isinstance(gains, LAWS[name][1]) if name in LAWS else True:
        gains = make_gains(name, gains)  # type: ignore[arg-type]
    return LAWS[name][0](gains, traj)


def gain_defaults(name: str) -> dict[str, object]:
    """Field -> default of law ``name``'s gains (None for optional fields left off)."""
    cls = LAWS[name][1]
    return {f.name: getattr(cls(), f.name) for f in dataclasses.fields(cls)}


#: The controller node's parameters fixed at start (all others are gains and may change).
FIXED_PARAMETERS = ("controller", "trajectory", "forward_command_topic")


def parameter_spec() -> dict[str, tuple[object, str]]:
    """The controller node's ROS parameters (name -> (default, description)): the law, the
    trajectory, the forward topic, and ``<law>.<gain>`` for every field of every law's gains
    (``<law>.saturate`` and ``<law>.torque_limits`` for the optional torque limits)."""
    spec: dict[str, tuple[object, str]] = {
        "controller": ("ppc", f"control law: one of {list(LAWS)}"),
        "trajectory": ("slow", "desired trajectory: slow (Section 4) or fast (Appendix)"),
        "forward_command_topic": ("", "if set, also publish Float64MultiArray efforts here"),
    }
    for law in LAWS:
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
    saturate = out.pop("saturate")
    make_gains(law, out, law)
    if not saturate:
        out["torque_limits"] = None
    return out
