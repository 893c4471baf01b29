"""A scenario's score: every recording of it scored (:mod:`scenarios.analysis.scoring`), the
comparison table printed, ``summary.json`` and the figures written (:func:`score_recordings`):
what ``scenarios/run.py`` does at the end of its runs and ``scenarios/score.py`` does again.
"""
from __future__ import annotations

import json
import struct
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mcap.exceptions import McapError
from rich.console import Console
from rich.table import Table

from ppc_controller_node.laws import label as law_label
from graph_common.conventions import TOPIC_JOINT_STATES, Outcome
from graph_common.formats.mcap_reader import topic_counts
from scenarios import command
from scenarios.command import escape
from scenarios.analysis.scoring import load_run, score_run


#: columns of the score table: (header, cell of a scored run); the first five after the
#: controller are the comparison, the rest describe the run
_COLUMNS = [
    ("E1 [rad]", lambda r: _fmt(r["rms_rad"][0])), ("E2 [rad]", lambda r: _fmt(r["rms_rad"][1])),
    ("E3 [rad]", lambda r: _fmt(r["rms_rad"][2])),
    ("max‖e1‖ t≥Ts [rad]", lambda r: _fmt(r["max_error_norm_after_settling_rad"], "n/a")),
    ("PPB", lambda r: _fmt(r["ppb_satisfied"], "n/a")),
    ("status", lambda r: r["status"]),
    ("entry [s]", lambda r: _fmt(r["first_entry_s"])),
    ("max|u| [N m]", lambda r: _fmt(max((x for x in r["max_abs_effort_Nm"] if x is not None),
                                        default=None))),
    ("diverged [s]", lambda r: _fmt(r["diverged_at_s"])),
    ("samples", lambda r: str(r["samples"])), ("wall [s]", lambda r: _fmt(r["wall_s"])),
]
#: below this console width the table is printed as two (comparison, then run facts)
WIDE = 156


def _fmt(x: object, none: str = "-") -> str:
    if x is None:
        return none
    if isinstance(x, bool):
        return "yes" if x else "NO"
    if isinstance(x, float):
        return f"{x:.3g}"
    return str(x)


#: what reading a recording that is damaged, cut short or not a recording raises
UNREADABLE = (OSError, ValueError, KeyError, struct.error, McapError)


def interrupted_summary(scenario_name: str, runs: list, out: Path, console: Console) -> dict:
    """After a stop (Ctrl-C): summary.json with each run's status, message and the samples its
    recording holds, not scored (reading a long run back takes seconds; ``score.py`` scores
    the recordings); returns the document."""
    rows = []
    for o in runs:
        try:
            samples = topic_counts(o.mcap).get(TOPIC_JOINT_STATES, 0) if o.mcap.is_file() else 0
        except UNREADABLE:
            samples = 0                  # the run's line says what became of its recording
        rows.append({"controller": o.controller, "status": o.status, "message": o.message,
                     "samples": samples, "mcap": str(o.mcap)})
    summary = {"scenario": scenario_name, "status": Outcome.overall({r["status"] for r in rows}),
               "runs": rows, "scored": False}
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    console.print(escape(f"summary: {out / 'summary.json'} (not scored: stopped; "
                         f"python scenarios/score.py {out}/*.mcap scores the recordings)"))
    return summary


def score_recordings(runs: list, out: Path, plots: bool = True,
                     wall_s: dict[str, float] | None = None, console: Console | None = None,
                     loaded: dict[Path, object] | None = None) -> dict:
    """Score, print, write summary.json (and figures); returns the summary document.

    ``runs`` are recording paths, or the orchestrator's RunOutcomes (their status, message and
    wall time go into the summary; a run without a readable recording is listed unscored).
    ``loaded``: recordings already read (path -> :class:`~scenarios.analysis.scoring.Run`,
    e.g. by the process that recorded them), not read again.
    """
    console = console or command.console()
    loaded, rows = {}, []
    scenario_name = None

    def load(item):
        p = Path(getattr(item, "mcap", item))
        try:
            run = (loaded or {}).get(p) or load_run(p)
            name = getattr(item, "controller", None) or run.scenario.get("controller", p.stem)
            wall = getattr(item, "wall_s", None)
            wall = round(wall, 2) if wall else (wall_s or {}).get(name)
            return (run, name, score_run(run, p, wall)), None
        except UNREADABLE as err:
            return None, err
        except MemoryError:             # never a wrong reason: the file may be sound
            return None, MemoryError(f"{p}: out of memory while scoring it (the file is not "
                                     "judged): score it again with more memory free")
        except Exception as err:        # any other file: not one this command can score
            return None, ValueError(f"{p}: not a recording scenarios/run.py made "
                                    f"({type(err).__name__}: {err})")
    # two at a time: reading a recording back is mostly zstd and numpy, which release the GIL
    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(load, runs))
    for item, (scored, err) in zip(runs, results):
        p = Path(getattr(item, "mcap", item))
        name = getattr(item, "controller", None)
        if err is not None:
            rows.append({"controller": name or p.stem, "status": getattr(item, "status", Outcome.FAILED),
                         "message": f"{getattr(item, 'message', '')} (no scores: {err})".strip(),
                         "samples": 0, "mcap": str(p)})
            continue
        run, name, row = scored
        scenario_name = scenario_name or run.scenario.get("name", p.parent.name)
        row["status"] = getattr(item, "status", None) or run.recording.get("status") or (
            Outcome.COMPLETED if run.recording.get("complete") else Outcome.INCOMPLETE)
        row["message"] = getattr(item, "message", "")
        rows.append(row)
        loaded[name] = run
    scenario_name = scenario_name or out.name
    print_table(console, scenario_name, rows)
    for r in rows:                 # the record tells what ran: gains changed during a run
        for c in r.get("parameter_changes") or ():
            console.print(escape(f"{law_label(r['controller'])}: parameter change at t = "
                                 f"{c['time_s']:.4f} s: {c['node']} {c['name']} = {c['value']}"))
    statuses = {r["status"] for r in rows}
    overall = Outcome.overall(statuses)
    summary = {"scenario": scenario_name, "status": overall, "runs": rows}
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if plots and loaded:
        # matplotlib loads only when a figure is drawn
        from scenarios.analysis.plots import scenario_figures
        figures = scenario_figures(str(scenario_name), loaded, out)
        console.print(escape(f"figures: {', '.join(str(f) for f in figures)}"))
    console.print(escape(f"summary: {out / 'summary.json'}"))
    return summary


def unscored(summary: dict) -> list[str]:
    """The runs of ``summary`` that have no score, each as ``recording (why)``: a file that
    could not be read (damaged, foreign, cut) or that holds no sample."""
    out = []
    for r in summary["runs"]:
        if "rms_rad" in r and r.get("samples"):
            continue
        why = r.get("message") or "no sample"
        why = why[1:-1] if why.startswith("(") and why.endswith(")") else why
        out.append(f"{r.get('mcap', r['controller'])} ({why})")
    return out


def print_table(console: Console, scenario_name: str, rows: list[dict]) -> None:
    """The score table; on a console narrower than :data:`WIDE`, as two tables that each fit."""
    bounds = sorted({(r["bound"]["gamma1"], r["bound"]["settling_time_s"])
                     for r in rows if "bound" in r})
    judged = (", ".join(f"‖e1‖ < {g:g} rad for t ≥ {ts:g} s" for g, ts in bounds)
              or "‖e1‖ < γ1 after Ts")
    title = (f"{scenario_name}: per-joint RMS tracking error E_i [rad] (paper Table 2), "
             f"PPB {judged}")
    parts = [_COLUMNS] if console.width >= WIDE else [_COLUMNS[:6], _COLUMNS[6:]]
    for i, cols in enumerate(parts):
        table = Table(title=escape(title if i == 0 else f"{scenario_name}: the runs"))
        table.add_column("controller", justify="right")
        for header, _ in cols:
            table.add_column(escape(header), justify="right")   # "[s]" is not rich markup
        for r in rows:
            label = escape(law_label(r["controller"]))     # a plug-in's, never markup
            if "rms_rad" not in r:      # not scored: its status only
                table.add_row(label, *[r["status"] if h == "status" else "-" for h, _ in cols])
            else:
                table.add_row(label, *[cell(r) for _, cell in cols])
        console.print(table)
