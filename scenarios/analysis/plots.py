"""Figures of a scenario like the paper's: tracking, errors with the PPB, control, kappa_hat and xi."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ppc_controller_node.laws import LABELS  # noqa: E402
from scenarios.analysis.scoring import Run, ppb  # noqa: E402

_MAX_POINTS = 4000


def _thin(n: int) -> slice:
    return slice(None, None, max(1, n // _MAX_POINTS))


def _per_joint(runs: dict[str, Run], title: str, ylabel: str, series, path: Path,
               bound: float | None = None, reference: bool = False) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for i, ax in enumerate(axes):
        for name, run in runs.items():
            s = _thin(len(run.t))
            ax.plot(run.t[s], series(run)[s, i], lw=1.0, label=LABELS.get(name, name))
        if reference and runs:
            run = next(iter(runs.values()))
            s = _thin(len(run.t))
            ax.plot(run.t[s], run.x_d[s, i], "k--", lw=1.0, label="x_d")
        if bound is not None:
            for b in (bound, -bound):
                ax.axhline(b, color="red", ls="--", lw=1.0)
        ax.set_ylabel(f"{ylabel} {i + 1}")
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(loc="upper right", ncol=3, fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def scenario_figures(name: str, runs: dict[str, Run], out: Path) -> list[Path]:
    """Write the PNG figures of one scenario into ``out``; returns their paths."""
    if not runs:
        return []
    _, gamma1 = ppb(next(iter(runs.values())).scenario)
    paths = [
        _per_joint(runs, f"{name}: tracking", "q [rad], joint", lambda r: r.q,
                   out / f"{name}_tracking.png", reference=True),
        _per_joint(runs, f"{name}: tracking errors (dashed red: PPB ±γ1)", "e1 [rad], joint",
                   lambda r: r.q - r.x_d, out / f"{name}_errors.png", bound=gamma1),
        _per_joint(runs, f"{name}: control signals", "u [N m], joint", lambda r: r.u,
                   out / f"{name}_control.png"),
    ]
    if "ppc" in runs:
        run = runs["ppc"]
        idx = {n: i for i, n in enumerate(run.diag_names)}
        fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
        s = _thin(len(run.t))
        axes[0].plot(run.t[s], run.diag[s, idx["kappa_hat"]])
        axes[0].set_ylabel("κ̂")
        axes[1].plot(run.t[s], run.diag[s, idx["xi"]], label="ξ")
        axes[1].set_ylabel("ξ")
        axes[1].set_xlabel("t [s]")
        for ax in axes:
            ax.grid(alpha=0.3)
        axes[0].set_title(f"{name}: PC adaptive states")
        fig.tight_layout()
        fig.savefig(out / f"{name}_adaptive.png", dpi=110)
        plt.close(fig)
        paths.append(out / f"{name}_adaptive.png")
    return paths
