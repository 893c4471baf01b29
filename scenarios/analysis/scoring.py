"""Offline scores of one recording, as in the paper's Table 2 and beyond.

Definitions (e1 = q - x_d per sample, from /joint_states and /ppc_controller/reference):

* ``rms_rad[i]`` = sqrt(mean_k e1_i(k)^2) over every sample of the run (the paper's E_i);
* ``rms_after_settling_rad[i]``: the same over t >= Ts;
* ``max_error_norm_after_settling_rad`` = max_{t >= Ts} |e1(t)|; ``ppb_satisfied``: that < gamma1
  and no divergence (None, "n/a": a run that ended before Ts without diverging);
* ``first_entry_s``: first t with |e1| < gamma1 (None if never);
* ``max_abs_effort_Nm[i]`` = max |u_i| and ``total_variation_Nm[i]`` = sum_k |u_i(k+1) - u_i(k)|
  of the commanded u (/effort_command);
* ``diverged_at_s``: stamp of the first sample whose state is non-finite or faster than the
  scenario's bound, else None.

Ts and gamma1 are the scenario's bound (:class:`scenarios.config.Bound`, the paper's PPB by
default), read from the recorded scenario: every controller of a scenario is judged against the
same bound, whatever its own gains. A recording whose scenario does not name its bound is not
scored (ValueError), never judged against a default.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graph_common import conventions as rc
from scenarios.config import Bound, Resolved, ScenarioError
from graph_common.formats.mcap_reader import read_metadata, read_tapes
from puma_sim_node.plant import healthy_rows
from ppc_controller_node.base import PUMA560_TORQUE_LIMITS_NM
from graph_common.formats.cdr import DIAGNOSTICS_FIELDS

TOPICS = [rc.TOPIC_JOINT_STATES, rc.TOPIC_REFERENCE, rc.TOPIC_EFFORT_COMMAND,
          rc.TOPIC_APPLIED_EFFORT]


@dataclass
class Run:
    """Aligned arrays of one recording (N samples) and its recorded scenario."""

    t: np.ndarray            # (N,) [s]
    q: np.ndarray            # (N, 3) [rad]
    qd: np.ndarray           # (N, 3) [rad/s]
    x_d: np.ndarray          # (N, 3) [rad]
    u: np.ndarray            # (N, 3) [N m]
    u_a: np.ndarray          # (N, 3) [N m]
    diag: np.ndarray         # (N, k) diagnostics: the message's fields, then the law's extras
    diag_names: list[str]    # their names (cdr.DIAGNOSTICS_FIELDS, then the law's EXTRA)
    scenario: dict           # the recorded scenario document (Resolved.record())
    recording: dict
    resolved: Resolved       # the same, parsed
    #: parameter changes accepted during the run, in order (None: the recording does not say,
    #: e.g. one recovered after its writer was killed; its /parameter_events channel does)
    parameter_changes: list[dict] | None

    @property
    def bound(self) -> Bound:
        """The bound this run is judged against: its scenario's."""
        return self.resolved.bound


def load_run(path: str | Path) -> Run:
    """Read a recording; samples are aligned on the /joint_states stamps."""
    meta = read_metadata(path)
    if "scenario" not in meta:
        raise ValueError(f"{path}: no 'scenario' metadata: not a recording of scenarios/run.py")
    try:
        resolved = Resolved.from_record(meta["scenario"], "scenario")
    except ScenarioError as err:
        raise ValueError(f"{path}: its recorded scenario is not readable: {err}") from None
    tapes = read_tapes(path, TOPICS, diagnostics=(rc.TOPIC_CONTROLLER_DIAGNOSTICS,))
    if not len(tapes[rc.TOPIC_JOINT_STATES].t_ns):
        raise ValueError(f"{path}: no /joint_states sample was recorded")
    js = tapes[rc.TOPIC_JOINT_STATES]
    t_ns = js.t_ns
    n = len(t_ns)

    def aligned(topic: str, field: str) -> np.ndarray:
        tape = tapes[topic]
        values = getattr(tape, field)
        width = values.shape[1] if values.ndim == 2 and values.size else len(tape.names) or 3
        out = np.full((n, width), np.nan)
        if not len(tape.t_ns) or not values.size:
            return out
        idx = np.searchsorted(t_ns, tape.t_ns)
        ok = (idx < n) & (t_ns[np.minimum(idx, n - 1)] == tape.t_ns)
        out[idx[ok]] = values[ok]
        return out

    diag_tape = tapes[rc.TOPIC_CONTROLLER_DIAGNOSTICS]
    return Run(t=t_ns * 1e-9, q=js.position, qd=js.velocity,
               x_d=aligned(rc.TOPIC_REFERENCE, "position"),
               u=aligned(rc.TOPIC_EFFORT_COMMAND, "effort"),
               u_a=aligned(rc.TOPIC_APPLIED_EFFORT, "effort"),
               diag=aligned(rc.TOPIC_CONTROLLER_DIAGNOSTICS, "values"),
               diag_names=diag_tape.names, scenario=meta["scenario"],
               recording=meta.get("recording", {}), resolved=resolved,
               parameter_changes=meta.get("parameter_changes", {}).get("changes"))


def score_arrays(t: np.ndarray, q: np.ndarray, qd: np.ndarray, x_d: np.ndarray, u: np.ndarray,
                 settling_time_s: float, gamma1: float, max_speed_rad_s: float = 1000.0) -> dict:
    """The metrics of the module docstring from aligned arrays."""
    bad = ~healthy_rows(np.ascontiguousarray(q, dtype=np.float64),
                        np.ascontiguousarray(qd, dtype=np.float64), float(max_speed_rad_s))
    diverged = float(t[np.argmax(bad)]) if bad.any() else None
    good = ~bad & np.isfinite(x_d).all(1)     # a last sample the controller never answered
    e1 = (q - x_d)[good]                        # (failed run) has no reference: not scored
    tg = t[good]
    norm = np.linalg.norm(e1, axis=1)
    after = tg >= settling_time_s
    inside = np.flatnonzero(norm < gamma1)
    uu = u[good]
    return {
        "rms_rad": np.sqrt(np.mean(e1 ** 2, axis=0)).tolist() if len(e1) else [None] * 3,
        "rms_after_settling_rad": (np.sqrt(np.mean(e1[after] ** 2, axis=0)).tolist()
                                   if after.any() else [None] * 3),
        "max_error_norm_after_settling_rad": float(norm[after].max()) if after.any() else None,
        # None (n/a): the run ended before Ts without diverging, so the bound was never due
        "ppb_satisfied": (None if not after.any() and diverged is None else
                          bool(after.any() and norm[after].max() < gamma1 and diverged is None)),
        "first_entry_s": float(tg[inside[0]]) if len(inside) else None,
        "max_abs_effort_Nm": np.nanmax(np.abs(uu), axis=0).tolist() if len(uu) else [None] * 3,
        "total_variation_Nm": np.nansum(np.abs(np.diff(uu, axis=0)), axis=0).tolist(),
        "diverged_at_s": diverged,
        "samples": int(len(t)),
    }


def torque_ratio(row: dict) -> float | None:
    """max_i |u_i| / limit_i of a scored run (its ``max_abs_effort_Nm``) against the PUMA 560
    torque limits (:data:`ppc_controller_node.base.PUMA560_TORQUE_LIMITS_NM`); > 1: the run
    needed more torque than the arm has; None: the run has no samples."""
    u = row["max_abs_effort_Nm"]
    return None if u[0] is None else max(a / b for a, b in zip(u, PUMA560_TORQUE_LIMITS_NM))


def score_run(run: Run, path: str | Path, wall_s: float | None = None) -> dict:
    """Scores of a loaded recording (see the module docstring) plus controller, the bound it
    was judged against, wall time, path."""
    b = run.bound
    changes = run.parameter_changes
    return {"controller": run.resolved.controllers[0], "bound": b.as_dict(),
            "parameter_changes": changes,
            **score_arrays(run.t, run.q, run.qd, run.x_d, run.u, b.settling_time_s, b.gamma1,
                           run.resolved.max_speed_rad_s),
            "extra": extra_summary(run),
            "wall_s": run.recording.get("wall_s") if wall_s is None else wall_s,
            "mcap": str(path), "complete": run.recording.get("complete")}


def extra_summary(run: Run) -> dict[str, dict[str, float | None]]:
    """The law's own diagnostics (its EXTRA, recorded under their names) over the run: for
    each, its ``final`` value and its ``min`` and ``max`` (None where it has no finite value)."""
    out = {}
    for i in range(len(DIAGNOSTICS_FIELDS), len(run.diag_names)):
        name, v = run.diag_names[i], run.diag[:, i]
        ok = v[np.isfinite(v)]
        out[name] = {"final": float(v[-1]) if len(v) and np.isfinite(v[-1]) else None,
                     "min": float(ok.min()) if ok.size else None,
                     "max": float(ok.max()) if ok.size else None}
    return out


def score_file(path: str | Path) -> dict:
    """Scores of one recording file."""
    return score_run(load_run(path), path)
