"""Registry of the five control laws: build any of them by name from a dict of gain overrides."""
from __future__ import annotations

import dataclasses

from ppc_controller_node.base import ControlLaw, gains_from_dict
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


def make_law(name: str, overrides: dict[str, object] | None = None,
             trajectory: str | Trajectory = "slow") -> ControlLaw:
    """A ready law ``name`` (see :data:`LAWS`) with its gains' overrides applied, following
    ``trajectory``."""
    traj = by_name(trajectory) if isinstance(trajectory, str) else trajectory
    return LAWS[name][0](make_gains(name, overrides), traj)


def gain_defaults(name: str) -> dict[str, object]:
    """Field -> default of law ``name``'s gains (None for optional fields left off)."""
    cls = LAWS[name][1]
    return {f.name: getattr(cls(), f.name) for f in dataclasses.fields(cls)}
