"""Figures of a scenario, read at a glance: tracking, per-joint errors on a log scale, ‖e1‖
against the prescribed bound, commanded and applied torque, and the PC's internal signals.

Every time axis marks Ts (dotted) and the fault onsets (dash-dot, named); the paper's figure
number is in the title where a figure matches one of the paper's.
"""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ppc_controller_node.laws import label as law_label  # noqa: E402
from scenarios.analysis.scoring import Run  # noqa: E402

#: |e| below this is drawn at it on the log scales (an exact 0 has no logarithm)
_FLOOR = 1e-9

#: (scenario, figure kind) -> the paper's figure(s) it matches
PAPER_FIGURES = {
    ("normal", "tracking"): "1", ("normal", "errors"): "2", ("normal", "control"): "3",
    ("normal", "pc"): "4",
    ("fault", "tracking"): "5, 8", ("fault", "errors"): "9", ("fault", "control"): "6, 10",
    ("fault", "pc"): "7",
    ("fault_severe", "errors"): "11", ("fault_severe", "control"): "12",
    ("backlash", "errors"): "13", ("backlash", "control"): "14",
    ("initial_out_of_bound", "tracking"): "15, 18", ("initial_out_of_bound", "errors"): "16, 19",
    ("initial_out_of_bound", "control"): "17, 20",
    ("inertia_uncertainty", "tracking"): "21", ("inertia_uncertainty", "errors"): "22",
    ("inertia_uncertainty", "control"): "23",
}


#: each law's line style in a figure, in the runs' order: laws that coincide stay visible
_STYLES = ("-", "--", "-.", ":")
#: a curve whose peak is more than this times the median peak of a panel's curves does not set
#: its axis (a diverged law's spike is clipped and marked)
_OUTLIER = 10.0


def _style(c: int) -> dict:
    """The line of the c-th law: its colour and a line style of its own."""
    return {"color": f"C{c}", "ls": _STYLES[c % len(_STYLES)],
            "lw": 1.4 if c % len(_STYLES) == 0 else 1.0}


def _clip(ax, curves: list[tuple[str, np.ndarray, np.ndarray]], floor: float = 0.0,
          around: np.ndarray | None = None) -> None:
    """Limit a linear axis so that no curve far off the others sets it: it spans ``around``
    (the reference a tracking panel compares with) and half its span again, else every curve
    (label, t, y) whose peak |y| is at most :data:`_OUTLIER` times the median peak of the
    curves, widened by 10 % and to ``±floor``. The curves that leave it (a law that diverged,
    a start-up spike) are named in one note: where each first does, and its extreme value."""
    peaks = [float(np.nanmax(np.abs(y))) if np.isfinite(y).any() else math.inf
             for _, _, y in curves]
    finite = [p for p in peaks if math.isfinite(p)]
    if not finite:
        return
    if around is not None and np.isfinite(around).any():
        lo, hi = float(np.nanmin(around)), float(np.nanmax(around))
        pad = 0.5 * max(hi - lo, 1e-12)
    else:
        cap = _OUTLIER * float(np.median(finite))
        if all(p <= cap for p in peaks):
            return                                 # every curve fits: matplotlib's own limits
        both = np.concatenate([y[np.isfinite(y)] for (_, _, y), p in zip(curves, peaks)
                               if p <= cap])
        lo, hi = float(both.min()), float(both.max())
        pad = 0.1 * max(hi - lo, 1e-12)
    lo, hi = min(lo - pad, -floor), max(hi + pad, floor)
    ax.set_ylim(lo, hi)
    beyond = []
    for (name, t, y), peak in zip(curves, peaks):
        out = np.flatnonzero(~np.isfinite(y) | (y > hi) | (y < lo))
        if out.size:
            beyond.append(f"{name} from {t[int(out[0])]:.3g} s (max |·| {peak:.3g})")
    if beyond:
        ax.annotate("beyond the axis: " + "; ".join(beyond), (0.01, 0.02),
                    xycoords="axes fraction", fontsize=7, va="bottom", ha="left", wrap=True,
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "gray",
                          "alpha": 0.85})


def events(scenario: dict) -> list[tuple[float, str]]:
    """(time [s], label) of every fault onset in a recorded scenario, in time order."""
    out = []
    for joint, stages in sorted((scenario.get("faults") or {}).items()):
        for stage, sec in (stages or {}).items():
            if isinstance(sec, dict) and "start_s" in sec:
                out.append((float(sec["start_s"]), f"{stage} {joint.replace('joint_', 'j')}"))
    return sorted(out)


def _marks(ax, scenario: dict, ts: float, label: bool = False) -> None:
    ax.axvline(ts, color="gray", ls=":", lw=1.0)
    for t, what in events(scenario):
        ax.axvline(t, color="purple", ls="-.", lw=0.8)
        if label:
            ax.annotate(what, (t, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                        rotation=90, va="top", ha="right", color="purple")
    if label:
        ax.annotate(f"Ts = {ts:g} s", (ts, 0.97), xycoords=("data", "axes fraction"),
                    xytext=(3, 0), textcoords="offset points", fontsize=9, va="top", ha="left",
                    color="dimgray", annotation_clip=False,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})


def _title(name: str, kind: str, text: str) -> str:
    fig = PAPER_FIGURES.get((name, kind))
    return f"{name}: {text}" + (f"  (paper Fig. {fig})" if fig else "")


def _bound(run: Run) -> tuple[float, float]:
    """(Ts [s], gamma1 [rad]) of the bound ``run`` is judged against (its scenario's)."""
    return run.bound.settling_time_s, run.bound.gamma1


def save(fig, path: Path, rect: tuple[float, float, float, float] | None = None) -> Path:
    """Lay out ``fig`` (within ``rect`` of the figure, to leave room for a figure legend),
    write it to ``path`` and close it; the figures of the scenarios, the sweeps and the
    studies all go through here."""
    fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _per_joint(name: str, kind: str, runs: dict[str, Run], text: str, ylabel: str, series,
               path: Path, log: bool = False, bound: float | None = None,
               reference: bool = False, applied: bool = False) -> Path:
    first = next(iter(runs.values()))
    ts, _ = _bound(first)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for i, ax in enumerate(axes):
        curves = []
        for c, (controller, run) in enumerate(runs.items()):
            y = series(run)[:, i]
            style = _style(c)
            ax.plot(run.t, np.maximum(np.abs(y), _FLOOR) if log else y, **style,
                    label=law_label(controller))
            curves.append((law_label(controller), run.t, y))
            if applied and not np.array_equal(run.u_a[:, i], y, equal_nan=True):
                ax.plot(run.t, run.u_a[:, i], lw=0.8, ls=":", color=style["color"],
                        alpha=0.7, label=f"{law_label(controller)} applied u_a")
                curves.append((f"{law_label(controller)} u_a", run.t, run.u_a[:, i]))
        if reference:
            ax.plot(first.t, first.x_d[:, i], "k--", lw=1.0, label="x_d")
        if bound is not None:
            ax.axhline(bound, color="red", ls="--", lw=1.0)
            if not log:
                ax.axhline(-bound, color="red", ls="--", lw=1.0)
        if log:
            ax.set_yscale("log")
        else:
            _clip(ax, curves, floor=bound or 0.0,
                  around=first.x_d[:, i] if reference else None)
        _marks(ax, first.scenario, ts, label=i == 0)
        ax.set_ylabel(f"{ylabel} {i + 1}")
        ax.grid(alpha=0.3, which="both" if log else "major")
    axes[0].set_title(_title(name, kind, text), fontsize=10)
    axes[-1].set_xlabel("t [s]")
    # one legend for the three panels, below them, where it covers no curve
    handles, labels = axes[0].get_legend_handles_labels()
    rows = math.ceil(len(labels) / 5)
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8, frameon=False)
    return save(fig, path, rect=(0, 0.035 * rows + 0.01, 1, 1))


def _norm_figure(name: str, runs: dict[str, Run], path: Path) -> Path:
    """‖e1‖ of every controller on a log scale against the PPB ‖e1‖ < γ1 / Φ(t)."""
    first = next(iter(runs.values()))
    ts, gamma1 = _bound(first)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for c, (controller, run) in enumerate(runs.items()):
        e = np.linalg.norm(run.q - run.x_d, axis=1)
        ax.semilogy(run.t, np.maximum(e, _FLOOR), **_style(c), label=law_label(controller))
    t = np.linspace(0.0, float(first.t[-1]) if len(first.t) else ts, 2000)
    order = 4.0
    phi = np.where(t < ts, 1.0 - np.clip(1.0 - t / ts, 0.0, 1.0) ** order, 1.0)
    with np.errstate(divide="ignore"):
        funnel = np.where(phi > 0, gamma1 / phi, np.inf)
    ax.semilogy(t, np.minimum(funnel, 1e3), "r--", lw=1.2, label="PPB γ1/Φ(t) (m = 4)")
    ax.axhline(gamma1, color="red", lw=0.6)
    _marks(ax, first.scenario, ts, label=True)
    ax.set_ylim(bottom=_FLOOR)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖e1‖ [rad]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=3, loc="lower right")
    ax.set_title(f"{name}: ‖e1‖ against the prescribed bound (‖z1‖ = Φ‖e1‖ < γ1)", fontsize=10)
    return save(fig, path)


def _pc_figure(name: str, run: Run, path: Path) -> Path:
    """The PC's internal signals: Φ(t), ξ(t), N(ξ(t)) and κ̂(t)."""
    idx = {n: i for i, n in enumerate(run.diag_names)}
    ts, _ = _bound(run)
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    panels = [("phi", "Φ (9)"), ("xi", "ξ (20)"), ("n_xi", "N(ξ) (19)"), ("kappa_hat", "κ̂ (16)")]
    for ax, (key, label) in zip(axes, panels):
        ax.plot(run.t, run.diag[:, idx[key]], lw=1.0)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        _marks(ax, run.scenario, ts, label=ax is axes[0])
    xi = run.diag[:, idx["xi"]]
    ok = xi[np.isfinite(xi)]
    if ok.size:     # the lobes' ends: where N changes sign for xi^2 sin xi
        for k in range(math.floor(ok.min() / math.pi), math.ceil(ok.max() / math.pi) + 1):
            axes[1].axhline(k * math.pi, color="gray", lw=0.5, ls="--")
            axes[1].annotate(f"{k}π" if k not in (0, 1) else ("0" if k == 0 else "π"),
                             (1.0, k * math.pi), xycoords=("axes fraction", "data"),
                             xytext=(3, 0), textcoords="offset points", fontsize=8,
                             va="center", ha="left", color="gray", annotation_clip=False)
    axes[3].set_yscale("log")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(_title(name, "pc", "the PC's scaling function, Nussbaum argument and "
                                         "gain, adaptive estimate"), fontsize=10)
    return save(fig, path)


def scenario_figures(name: str, runs: dict[str, Run], out: Path) -> list[Path]:
    """Write the PNG figures of one scenario into ``out``; returns their paths."""
    if not runs:
        return []
    _, gamma1 = _bound(next(iter(runs.values())))
    paths = [
        _per_joint(name, "tracking", runs, "tracking", "q [rad], joint", lambda r: r.q,
                   out / f"{name}_tracking.png", reference=True),
        _per_joint(name, "errors", runs, "|e1,i| on a log scale (dashed red: γ1)",
                   "|e1| [rad], joint", lambda r: r.q - r.x_d, out / f"{name}_errors.png",
                   log=True, bound=gamma1),
        _norm_figure(name, runs, out / f"{name}_norm.png"),
        _per_joint(name, "control", runs, "commanded u (solid), applied u_a (dotted) where "
                   "they differ", "u [N m], joint", lambda r: r.u, out / f"{name}_control.png",
                   applied=True),
    ]
    if "ppc" in runs:
        paths.append(_pc_figure(name, runs["ppc"], out / f"{name}_pc.png"))
    return paths
