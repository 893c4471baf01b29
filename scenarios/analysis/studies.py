"""The studies of where each law really holds (beyond the paper), run as kinds of
``scenarios/sweep.py``: each is a list of :func:`scenarios.sweep.run_task` tasks, a summary of
their results and a figure.

``limit``: every Table 2 cell (the paper's scenarios x the paper's laws and the PC's variants)
at control and integration rates 5 ... 80 kHz, each run scored on the 5 kHz grid, with the
extrapolated continuous-time limit (:func:`extrapolate`) and the lowest rate within 1 % of it.
``offset_rate``: the paper's PC in scenario 1 from an initial offset on q2, over offset x rate.
``continuous``: the PC family's Table 2 cells, ``unknown_direction`` and the offset map's runs
in continuous time (``scenarios/backends/continuous.py``), each at every tolerance of
:data:`CONTINUOUS_RTOLS` (its tolerance study). ``rate``: the lowest control rate at which each
law keeps the bound in each scenario of Table 2 (``tasks.rate_search_task``, a bisection).
``edge``: the envelope refined where a verdict changes (:func:`edge_tasks`).
``envelope``: every law over fault severity x onset x the joints affected (:data:`LEVELS`,
:data:`ONSETS`, :data:`LAYOUTS`), with the actuators unlimited and at the PUMA 560 torque
limits. ``torque``: every Table 2 scenario and law with the actuators at the PUMA 560 limits.
``inertia``: every law's E against the scale of scenario 5's inertial draw, on the paper's
slow trajectory (inertia only) and on the fast one with the gravity constants drawn too.
"""
from __future__ import annotations

import math
from pathlib import Path
from ppc_controller_node.laws import label
from scenarios.analysis.scoring import bound_word

#: the kinds of study (where each law really holds), each a kind of ``scenarios/sweep.py``
STUDIES = ["limit", "offset_rate", "continuous", "rate", "envelope", "edge", "torque",
           "inertia", "tuned", "tuned_envelope"]

#: the laws of the studies, the sweeps and the report's tables: the paper's five, the PC's
#: named variants (ppc_no_feedforward is an experiment, not a row), computed torque
LAWS = ["pid", "smpid", "logblf", "tanblf", "ppc", "ppc_deadzone", "ppc_limited", "ppc_shaped",
        "ctc"]
#: the paper's scenarios (its Table 2)
PAPER_SCENARIOS = ["normal", "fault", "backlash", "initial_out_of_bound", "inertia_uncertainty"]
#: rates of the convergence study [Hz]; each a multiple of the first, on whose grid it is scored
LIMIT_RATES = [5000.0, 10000.0, 20000.0, 40000.0, 80000.0]
#: the convergence study's laws (computed torque is not in Table 2)
LIMIT_LAWS = LAWS[:-1]


def limit_tasks(duration_s: float, rates: list[float] | None = None,
                scenarios: list[str] | None = None, laws: list[str] | None = None) -> list[dict]:
    rates = rates or LIMIT_RATES
    bad = [r for r in rates if not (r > 0 and (r / rates[0]).is_integer())]
    if bad:
        raise ValueError(f"--rates: each rate must be a whole multiple of the first "
                         f"({rates[0]:g} Hz), got {bad}")
    return [{"scenario": s, "controller": c, "duration_s": duration_s, "rate_hz": r,
             "keep_every": int(round(r / rates[0]))}
            for s in scenarios or PAPER_SCENARIOS for c in laws or LIMIT_LAWS for r in rates]


def extrapolate(rates: list[float], values: list[float]) -> tuple[float | None, float | None]:
    """(limit, order p) of values(h) = limit + c h^p from the three finest of ``rates`` (each
    twice the one before): p = log2(d1 / d2) of the last two differences (Richardson). When the
    differences do not shrink geometrically (0 < d2 / d1 < 1, same sign) the finest value is
    returned with p = None; when a value is missing (a run diverged), (None, None)."""
    if any(v is None or not math.isfinite(v) for v in values[-3:]):
        return None, None
    a, b, c = values[-3:]
    d1, d2 = b - a, c - b
    if d2 == 0.0:
        return c, None
    ratio = d2 / d1 if d1 != 0.0 else math.inf
    if not 0.0 < ratio < 1.0:
        return c, None
    step = rates[-1] / rates[-2]
    p = -math.log(ratio) / math.log(step)
    return c + d2 / (step ** p - 1.0), p


def summarize_limit(results: list[dict]) -> list[dict]:
    """Per scenario x law x joint: E at each rate, the limit, the order, the lowest rate within
    1 % of the limit, and the outcome (kept / lost / diverged) at each rate."""
    rates = sorted({r["rate_hz"] for r in results})
    by = {(r["scenario"], r["controller"], r["rate_hz"]): r for r in results}
    cells = []
    for scen, law in dict.fromkeys((r["scenario"], r["controller"]) for r in results):
        runs = [by[(scen, law, rate)] for rate in rates]
        outcome = [outcome_of(r) for r in runs]
        for j in range(3):
            e = [None if r["diverged_at_s"] is not None else r["rms_rad"][j] for r in runs]
            lim, p = extrapolate(rates, e)
            within = next((rate for rate, x in zip(rates, e) if x is not None and lim
                           and abs(x - lim) <= 0.01 * abs(lim)), None)
            cells.append({"scenario": scen, "controller": law, "joint": j + 1, "rates_hz": rates,
                          "E": e, "limit": lim, "order": p, "within_1pc_hz": within,
                          "outcome": outcome})
    return cells


def outcome_of(r: dict) -> str:
    """kept (the bound after Ts), lost, diverged, or n/a (the run ended before Ts)."""
    if r["diverged_at_s"] is not None:
        return "diverged"
    return bound_word(r)


#: offsets on q2 [rad] and rates [Hz] of the offset x rate map
OFFSETS = [0.0, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1]
OFFSET_RATES = [5000.0, 10000.0, 20000.0, 50000.0, 100000.0]


def offset_rate_tasks(duration_s: float, laws: list[str] | None = None) -> list[dict]:
    return [{"scenario": "normal", "controller": c, "duration_s": duration_s, "rate_hz": rate,
             "initial_offset": [0.0, off, 0.0], "keep_every": int(round(rate / 5000.0))}
            for c in laws or ["ppc"] for off in OFFSETS for rate in OFFSET_RATES]


#: the continuous-time baseline's relative tolerances: each of its runs at each (the tolerance
#: study; the absolute tolerance is ``tasks.ATOL_PER_RTOL`` times it)
CONTINUOUS_RTOLS = [1e-6, 1e-8]
#: its laws: the paper's PC and the variants whose continuous-time form is another law
#: (ppc_limited's limit L / (|N| Λ2 h) vanishes with h: in continuous time it is ppc)
CONTINUOUS_LAWS = ["ppc", "ppc_deadzone", "ppc_shaped"]
#: the scenarios without a continuous-time form here (backlash: a sampled hysteresis)
NOT_CONTINUOUS = ("backlash",)


def continuous_tasks(duration_s: float, search_s: float = 20.0,
                     offset_s: float = 10.0) -> list[dict]:
    """Every rtol x: the Table 2 cells of :data:`CONTINUOUS_LAWS` (``duration_s``), the paper's
    PC in ``unknown_direction`` from ξ(0) = 0 (``search_s``, the sign search's horizon) and in
    ``polarity_reversal`` (alive at the reversal, ``duration_s``), and the offset map's runs
    (``offset_s``)."""
    runs = [{"study": "table2", "scenario": s, "controller": c, "duration_s": duration_s}
            for s in PAPER_SCENARIOS if s not in NOT_CONTINUOUS for c in CONTINUOUS_LAWS]
    runs += [{"study": "search", "scenario": "unknown_direction", "controller": "ppc",
              "duration_s": search_s},
             {"study": "reversal", "scenario": "polarity_reversal", "controller": "ppc",
              "duration_s": duration_s}]
    runs += [{"study": "offset", "scenario": "normal", "controller": "ppc",
              "duration_s": offset_s, "initial_offset": [0.0, off, 0.0]} for off in OFFSETS]
    return [{**r, "solver": "continuous", "rtol": tol} for r in runs for tol in CONTINUOUS_RTOLS]


def rate_tasks(duration_s: float, scenarios: list[str], laws: list[str] | None = None
               ) -> list[dict]:
    """The rate search (``tasks.rate_search_task``) of every law x scenario."""
    return [{"scenario": s, "controller": c, "duration_s": duration_s, "rate_search": True}
            for s in scenarios for c in laws or LAWS]


def summarize_rates(results: list[dict]) -> dict[str, dict[str, float | None]]:
    """law -> scenario -> the lowest rate found [Hz] (None: not kept up to the grid's top)."""
    out: dict[str, dict] = {}
    for r in results:
        out.setdefault(r["controller"], {})[r["scenario"]] = r["lowest_rate_hz"]
    return out


def continuous_case(r: dict) -> str:
    """A continuous-time run's case, as the report and its claims name it."""
    if r["study"] == "offset":
        return f"{r['scenario']}/{r['controller']}/offset {r['initial_offset'][1]:g} rad"
    return f"{r['scenario']}/{r['controller']}"


def summarize_continuous(results: list[dict]) -> list[dict]:
    """Per case (:func:`continuous_case`): its outcome, E and max |u| at each tolerance, the
    change of E between the loosest and the tightest tolerance (max_i |ΔE_i| / max_i E_i at
    the tightest; None where a run diverged), and whether every tolerance gave the same
    outcome."""
    cases = []
    for case in dict.fromkeys(continuous_case(r) for r in results):
        runs = sorted((r for r in results if continuous_case(r) == case),
                      key=lambda r: -r["rtol"])
        es = [r["rms_rad"] for r in runs if r["diverged_at_s"] is None and r["rms_rad"][0]
              is not None]
        change = (max(abs(a - b) for a, b in zip(es[0], es[-1])) / max(es[-1])
                  if len(es) == len(runs) and len(es) > 1 and max(es[-1]) > 0.0 else None)
        first = runs[0]
        cases.append({"case": case, "study": first["study"], "scenario": first["scenario"],
                      "controller": first["controller"],
                      "initial_offset": first.get("initial_offset"),
                      "rtols": [r["rtol"] for r in runs],
                      "outcome": [outcome_of(r) for r in runs],
                      "E": [r["rms_rad"] for r in runs],
                      "diverged_at_s": [r["diverged_at_s"] for r in runs],
                      "max_abs_effort_Nm": [r["max_abs_effort_Nm"] for r in runs],
                      "evaluations": [r["evaluations"] for r in runs],
                      "tolerance_change": change,
                      "agreed": len({outcome_of(r) for r in runs}) == 1})
    return cases


#: fault severities of the envelope: name -> (bias multiplier m, effectiveness loss b, the
#: gain c [N m/rad] of a position-proportional bias c q_j); "paper" is scenario 2's.
LEVELS = {"paper": (1.0, 0.15, 0.0), "2x": (2.0, 0.5, 20.0), "3x": (3.0, 0.65, 30.0),
          "4x": (4.0, 0.8, 40.0)}
def severity(s: float) -> tuple[float, float, float]:
    """(m, b, c) of severity s in [1, 4]: piecewise linear through :data:`LEVELS` (paper at
    s = 1, 2x at 2, 3x at 3, 4x at 4)."""
    anchors = list(LEVELS.values())
    if not 1.0 <= s <= len(anchors):
        raise ValueError(f"severity must be in [1, {len(anchors)}], got {s!r}")
    k = min(int(s), len(anchors) - 1)
    w = s - k
    return tuple(a + w * (b - a) for a, b in zip(anchors[k - 1], anchors[k]))


def edge_tasks(envelope: dict) -> list[dict]:
    """Where a law's envelope verdict changes from one severity to the next (kept at one,
    not at the next, for an onset, joints and limits), the search of the severity at which it
    stops keeping the bound between them (``tasks.edge_search_task``)."""
    res = envelope["results"]
    by = {(r["controller"], r["level"], r["onset"], r["layout"], r["torque_limited"]): r
          for r in res}
    names = list(envelope["levels"])
    out = []
    for c, _, on, la, lim in dict.fromkeys((r["controller"], 0, r["onset"], r["layout"],
                                            r["torque_limited"]) for r in res):
        for k in range(len(names) - 1):
            a, b = by[(c, names[k], on, la, lim)], by[(c, names[k + 1], on, la, lim)]
            if outcome_of(a) == "kept" and outcome_of(b) != "kept":
                out.append({"scenario": "fault", "controller": c, "duration_s":
                            a["duration_s"], "onset": on, "layout": la, "torque_limited": lim,
                            "edge_search": True, "low": k + 1.0, "high": k + 2.0,
                            **({"gains": a["gains"], "tuned": True} if a.get("tuned") else {})})
    return out


#: onsets of the envelope: name -> (bias start, effectiveness-loss start) [s]
ONSETS = {"20/30 s": (20.0, 30.0), "8/12 s": (8.0, 12.0), "2/3 s": (2.0, 3.0)}
#: the joints affected: name -> (joints with the bias, joints with the effectiveness loss)
LAYOUTS = {"paper (bias j1, loss j2)": ((1,), (2,)), "both on j1, j2": ((1, 2), (1, 2)),
           "both on all": ((1, 2, 3), (1, 2, 3)), "loss only, all": ((), (1, 2, 3)),
           "bias only, all": ((1, 2, 3), ())}


def envelope_faults(level: str | float, onset: str, layout: str) -> dict:
    """The scenario file's ``faults`` section of one envelope cell; ``level`` a name of
    :data:`LEVELS` or a severity s in [1, 4] (:func:`severity`)."""
    m, b, c = LEVELS[level] if isinstance(level, str) else severity(level)
    t_bias, t_loss = ONSETS[onset]
    bias_on, loss_on = LAYOUTS[layout]
    out: dict = {}
    for j in (1, 2, 3):
        joint: dict = {}
        if j in bias_on:
            expr = f"{m:g}*(30*sin(q1*q2) + 19*cos(qd1*q2))" + (f" + {c:g}*q{j}" if c else "")
            joint["bias"] = {"start_s": t_bias, "expression": expr}
        if j in loss_on:
            joint["effectiveness"] = {"start_s": t_loss, "b": b, "a": 10.0}
        if joint:
            out[f"joint_{j}"] = joint
    return out


def envelope_tasks(duration_s: float, laws: list[str] | None = None,
                   tuned: dict[str, dict] | None = None) -> list[dict]:
    """Every cell for every law, unlimited and torque-limited; with ``tuned`` (law -> gains,
    as ``scenarios/tune.py`` writes them) each law runs with those gains (laws without are
    left out)."""
    laws = [c for c in laws or LAWS if tuned is None or tuned.get(c)]
    return [{"scenario": "fault", "controller": c, "duration_s": duration_s, "level": lv,
             "onset": on, "layout": la, "torque_limited": lim,
             "faults": envelope_faults(lv, on, la),
             **({"gains": tuned[c], "tuned": True} if tuned else {})}
            for lim in (False, True) for c in laws for lv in LEVELS for on in ONSETS
            for la in LAYOUTS]


def summarize_envelope(results: list[dict]) -> dict[str, dict[str, int]]:
    """"<law>" / "<law> limited" -> count of kept / lost / diverged cells."""
    out: dict[str, dict[str, int]] = {}
    for r in results:
        d = out.setdefault(r["controller"] + (" limited" if r["torque_limited"] else ""),
                           {"kept": 0, "lost": 0, "diverged": 0})
        d[outcome_of(r)] += 1
    return out


def torque_tasks(duration_s: float, scenarios: list[str], laws: list[str] | None = None
                 ) -> list[dict]:
    return [{"scenario": s, "controller": c, "duration_s": duration_s, "torque_limited": True}
            for s in scenarios for c in laws or LAWS]


def tuned_tasks(duration_s: float, scenarios: list[str], tuned: dict[str, dict],
                laws: list[str] | None = None) -> list[dict]:
    """Table 2 with the tuned gains (``tuned``: law -> gains), unlimited and torque-limited."""
    return [{"scenario": s, "controller": c, "duration_s": duration_s, "gains": tuned[c],
             "tuned": True, "torque_limited": lim}
            for lim in (False, True) for s in scenarios for c in laws or LAWS if tuned.get(c)]


#: scales of the inertial draw (x the published tolerances) and the two settings it is run in:
#: the paper's scenario 5 (slow, inertia only) and the fast trajectory with gravity drawn too
INERTIA_SCALES = [0.0, 1.0, 3.0, 10.0]
INERTIA_SETTINGS = {"slow, inertia (the paper's)": "inertia_uncertainty",
                    "fast, inertia and gravity": "inertia_uncertainty_fast"}


def inertia_tasks(duration_s: float, laws: list[str] | None = None) -> list[dict]:
    return [{"scenario": scen, "setting": name, "controller": c, "duration_s": duration_s,
             "inertia_scale": k} for name, scen in INERTIA_SETTINGS.items()
            for c in laws or LAWS for k in INERTIA_SCALES]


def summarize_inertia(results: list[dict]) -> dict[str, dict[str, list]]:
    """setting -> law -> per scale, max_i |E_i(scale) / E_i(0) - 1| (None: diverged)."""
    out: dict[str, dict[str, list]] = {}
    base = {(r["setting"], r["controller"]): r for r in results if r["inertia_scale"] == 0.0}
    for r in results:
        b = base[(r["setting"], r["controller"])]
        change = None
        if r["diverged_at_s"] is None and b["diverged_at_s"] is None:
            change = max(abs(x / y - 1.0) for x, y in zip(r["rms_rad"], b["rms_rad"]))
        out.setdefault(r["setting"], {}).setdefault(r["controller"], []).append(change)
    return out


# ------------------------------------------------------------------------------------ figures
OUTCOME_COLOR = {"kept": "tab:green", "lost": "tab:orange", "diverged": "tab:red"}


def plot_limit(results: list[dict], out: Path) -> Path:
    """E_i against the rate, one panel per scenario, a line per law and joint."""
    # matplotlib loads only when a figure is drawn
    from scenarios.analysis.plots import plt, save
    scen = list(dict.fromkeys(r["scenario"] for r in results))
    fig, axes = plt.subplots(1, len(scen), figsize=(3.2 * len(scen), 4), sharey=True,
                             squeeze=False)
    rates = sorted({r["rate_hz"] / 1000 for r in results})
    for ax, s in zip(axes[0], scen):
        for k, c in enumerate(dict.fromkeys(r["controller"] for r in results)):
            rs = sorted((r for r in results if r["scenario"] == s and r["controller"] == c),
                        key=lambda r: r["rate_hz"])
            y = [max(r["rms_rad"]) if r["diverged_at_s"] is None else math.nan for r in rs]
            # a marker and a line style per law: laws of equal E stay visible
            ax.loglog([r["rate_hz"] / 1000 for r in rs], y, marker="os^vDx*+"[k % 8],
                      ls=("-", "--", "-.", ":")[k % 4], ms=4, mfc="none",
                      label=label(c) if s == scen[0] else None)
        ax.set_title(s, fontsize=9)
        ax.set_xticks(rates, [f"{x:g}" for x in rates])
        ax.minorticks_off()
        ax.set_xlabel("rate [kHz]")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("max_i E_i [rad] (gaps: diverged)")
    fig.legend(loc="lower center", ncol=8, fontsize=8)
    return save(fig, out / "limit.png", rect=(0, 0.08, 1, 1))


def plot_offset_rate(results: list[dict], out: Path) -> Path:
    """The paper's PC: initial offset on q2 against the rate, one mark per run."""
    # matplotlib loads only when a figure is drawn
    from scenarios.analysis.plots import plt, save
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in results:
        o = outcome_of(r)
        ax.scatter(max(r["initial_offset"][1], 3e-4), r["rate_hz"] / 1000,
                   color=OUTCOME_COLOR[o], marker="o" if o == "kept" else "x", s=40)
    for o, col in OUTCOME_COLOR.items():
        ax.scatter([], [], color=col, marker="o" if o == "kept" else "x", label=o)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("initial offset on q2 [rad] (0 drawn at 3e-4)")
    ax.set_ylabel("rate [kHz]")
    ax.legend(fontsize=8)
    ax.set_title(f"PC (paper's law), scenario 1 from q2(0) = x_d,2(0) + offset, "
                 f"{results[0]['duration_s']:g} s", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    return save(fig, out / "offset_rate.png")


def plot_envelope(results: list[dict], out: Path, prefix: str = "envelope") -> list[Path]:
    """Per law: a severity x onset grid per joint layout, unlimited (top) and at the PUMA 560
    torque limits (bottom); colour the outcome, text the max ||e1|| after Ts."""
    # matplotlib loads only when a figure is drawn
    from scenarios.analysis.plots import plt, save
    paths = []
    for c in dict.fromkeys(r["controller"] for r in results):
        fig, axes = plt.subplots(2, len(LAYOUTS), figsize=(3.6 * len(LAYOUTS), 5.6),
                                 squeeze=False)
        for i, lim in enumerate((False, True)):
            for j, la in enumerate(LAYOUTS):
                ax = axes[i][j]
                by = {(r["level"], r["onset"]): r for r in results if r["controller"] == c
                      and r["layout"] == la and r["torque_limited"] == lim}
                for x, lv in enumerate(LEVELS):
                    for y, on in enumerate(ONSETS):
                        r = by[(lv, on)]
                        o = outcome_of(r)
                        ax.add_patch(plt.Rectangle((x - 0.5, y - 0.5), 1, 1,
                                                   color=OUTCOME_COLOR[o], alpha=0.6))
                        v = r["max_error_norm_after_settling_rad"]
                        ax.text(x, y, "div." if o == "diverged" or v is None else f"{v:.1e}",
                                ha="center", va="center", fontsize=7)
                ax.set_xlim(-0.5, len(LEVELS) - 0.5)
                ax.set_ylim(-0.5, len(ONSETS) - 0.5)
                ax.set_xticks(range(len(LEVELS)), list(LEVELS), fontsize=7)
                ax.set_yticks(range(len(ONSETS)), list(ONSETS), fontsize=7)
                ax.set_title(f"{la}" + (", torque-limited" if lim else ""), fontsize=8)
                if i == 1:
                    ax.set_xlabel("severity", fontsize=8)
                if j == 0:
                    ax.set_ylabel("onset (bias / loss)", fontsize=8)
        fig.suptitle(f"{label(c)}" + (" (tuned gains)" if prefix != "envelope" else "")
                     + f": fault-tolerance envelope ({results[0]['duration_s']:g} s; "
                     "green kept, orange lost, red diverged; max ‖e1‖ after Ts [rad])",
                     fontsize=9)
        paths.append(save(fig, out / f"{prefix}_{c}.png"))
    return paths
