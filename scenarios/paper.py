"""Reproduce the paper: every shipped scenario x six controllers (the paper's five and computed
torque), then ``report.md`` with figures.

    python scenarios/paper.py [--out report] [--backend inprocess] [--jobs 2] [--duration S]
                              [--sweeps]

Runs every shipped scenario (default backend ``inprocess``: bit-identical to the ROS graph, see
the determinism test; one scenario is cross-checked through the process graph), writes each
scenario's ``summary.json`` and figures under OUT/, and OUT/report.md: our Table 2 beside the
paper's values and a checklist of the paper's claims, each marked with the number that decides
it. The report's sections beyond Table 2 quote the sweeps and experiments of
``scenarios/sweep.py`` and ``scenarios/analysis/experiments.py`` from OUT/sweeps (committed);
``--sweeps`` runs them again first, at their full horizons (with the studies of
``scenarios/analysis/studies.py`` and the tuning of ``scenarios/tune.py``, about half an
hour more on two cores). The recordings (OUT/runs/) stay out of git; report.md, the
summaries, the figures, the sweeps' and the tuning's results are committed and regenerated
with this command.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import signal
import subprocess
import sys
import time
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

from scenarios import command

command.start()                                 # before the imports that start numpy and numba
import numpy as np
from rich.console import Console

from ppc_controller_node.laws import PC_LAWS, label, make_law
from graph_common import process
from graph_common.conventions import Outcome
from scenarios.backends._domain import lease_domain
from scenarios import preflight
from scenarios.analysis import sections
from scenarios.analysis.claims import (EFFORT_BOUND_NM, Claim, paper_claims, render,
                                       write_claims)
from scenarios.analysis.plots import scenario_figures
from scenarios.analysis.scoring import bound_word, load_run, torque_ratio
from scenarios.analysis.studies import STUDIES
from scenarios.analysis.tasks import SCENARIOS
from scenarios.backends.inprocess import record
from scenarios.backends.orchestrator import BACKENDS, RunOutcome, recording_path
from scenarios.command import Failed, Parser, Refused, escape, number, whole
from scenarios.config import SCENARIO_DIR, ends_before_ts, load_scenario, resolve
from graph_common.formats.mcap_reader import read_tapes
from scenarios.jobs import FIGURE_KINDS, OutputFolder, prepare_runs, run_all, started_first
from scenarios.analysis.summary import UNREADABLE, score_recordings, unscored

#: the scenarios the paper's claims are checked on (the two beyond it have their own section)
CLAIMED = SCENARIOS[:9]
PAPER_NUMBER = {"normal": 1, "fault": 2, "backlash": 3, "initial_out_of_bound": 4,
                "inertia_uncertainty": 5}
#: the table's controllers: the paper's five, the PC's named variants below the paper's PC,
#: then computed torque (a shipped plug-in law)
ORDER = sections.ORDER
#: The cross-check runs scenario 2 with its fault onsets moved from 20 s and 30 s to these [s],
#: so that a short run through the process graph goes through both faults.
CROSS_CHECK_ONSETS = {"bias": 2.0, "effectiveness": 3.0}
CROSS_CHECK_S = 4.0

#: The paper's Table 2 (E1, E2, E3 in rad), quoted as printed. Its scenario 5 rows repeat the
#: scenario 1 rows digit for digit.
PAPER_TABLE2 = {
    "normal": {"pid": (5.1e-4, 0.0341, 0.0142), "smpid": (9.9e-6, 8.01e-4, 5.07e-5),
               "logblf": (2.6e-5, 0.001, 1.3e-4), "tanblf": (1.75e-8, 1.75e-8, 1.75e-8),
               "ppc": (3.58e-4, 3.73e-4, 3.77e-4)},
    "fault": {"pid": (6.77e3, 2.25e4, 400.0), "smpid": (5.1e-4, 1.43e3, 6.783),
              "logblf": (0.057, 0.073, 0.011), "tanblf": (6.29e-4, 3.63e-4, 1.75e-8),
              "ppc": (3.87e-4, 4.96e-4, 1.3e-4)},
    "backlash": {"pid": (0.001, 0.014, 0.0058), "smpid": (7.32e-4, 0.002, 7.34e-4),
                 "logblf": (0.0013, 0.065, 0.0405), "tanblf": (4.02e-6, 4.82e-5, 1.39e-4),
                 "ppc": (3.58e-4, 3.73e-4, 3.74e-4)},
    "initial_out_of_bound": {"pid": (0.01, 0.126, 0.03), "smpid": (0.2057, 27.38, 1.07),
                             "logblf": (0.002, 0.095, 0.04), "tanblf": (9.31e-7, 0.147, 0.04),
                             "ppc": (0.001, 0.061, 0.02)},
    "inertia_uncertainty": {"pid": (5.1e-4, 0.0341, 0.0142), "smpid": (9.9e-6, 8.01e-4, 5.07e-5),
                            "logblf": (2.6e-5, 0.001, 1.3e-4),
                            "tanblf": (1.75e-8, 1.75e-8, 1.75e-8),
                            "ppc": (3.58e-4, 3.73e-4, 3.77e-4)},
}


def _e(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.3g}"


def ppb_cell(r: dict) -> str:
    """"yes" / "no" / "n/a" (:func:`bound_word`), and in the same cell, when the run kept the
    bound with more torque than the PUMA 560 has, how much more."""
    word, x = bound_word(r, "yes", "no"), torque_ratio(r)
    if word == "yes" and x is not None and x > 1.0:
        return f"yes, with {_e(x)}× the torque limit"
    return word


def table2(summaries: dict[str, dict]) -> list[str]:
    """Markdown: our E_i beside the paper's, scenario by scenario: the paper's five laws (the
    PC is the paper's law as printed), then the PC's named variants and computed torque."""
    out = ["| scenario | controller | E1 ours | E1 paper | E2 ours | E2 paper | E3 ours | "
           "E3 paper | PPB after Ts | diverged at [s] |", "|" + "---|" * 10]
    for name in SCENARIOS:
        runs = {r["controller"]: r for r in summaries[name]["runs"]}
        row = f"{PAPER_NUMBER[name]} ({name})" if name in PAPER_NUMBER else name
        for c in ORDER:
            r = runs[c]
            paper = PAPER_TABLE2.get(name, {}).get(c, (None, None, None))
            cells = []
            for i in range(3):
                cells += [_e(r["rms_rad"][i]), _e(paper[i])]
            div = _e(r["diverged_at_s"])
            if r["diverged_at_s"] is not None:     # E is then an RMS over what ran
                div += f" (E over {r['samples']} samples)"
            out.append(f"| {row} | {label(c)} | " + " | ".join(cells)
                       + f" | {ppb_cell(r)} | {div} |")
    return out


#: counter-examples findings.md names of a claim (claims.json keeps every one)
FINDINGS_SHOWN = 6
#: the PC's named variants, below the paper's law in every table
VARIANTS = [c for c in ORDER if c in PC_LAWS and c != "ppc"]


def claims(summaries: dict[str, dict], adaptive: dict[str, tuple[float, float]],
           limited: dict | None = None, scaled: Claim | None = None) -> tuple[dict, list[str]]:
    """The paper's claims judged on its law (``ppc``) and, claims 1 and 4, on each named
    variant (:func:`scenarios.analysis.claims.paper_claims`), by key, and the report's lines
    of them (``templates/claims.md.j2``). ``limited``: the torque-limited runs (scenario -> law
    -> result), where they were run; ``scaled``: the verdict on PID's and SMPID's gains scaled
    (:func:`scenarios.analysis.verdicts.benchmark_claims`), where that experiment was run."""
    judged = paper_claims(summaries, CLAIMED, adaptive, set2_start(), VARIANTS)
    runs = {s: {r["controller"]: r for r in summaries[s]["runs"]} for s in CLAIMED}
    worst_kept = {v: max((runs[s][v]["max_error_norm_after_settling_rad"] or 0.0
                          for s in CLAIMED if f"{s}/{v}" not in
                          judged[f"{v}_keeps_the_bound"].counter_examples), default=None)
                  for v in VARIANTS}
    e_ratio = {v: [a / b for a, b in zip(runs["normal"][v]["rms_rad"],
                                         runs["normal"]["ppc"]["rms_rad"])] for v in VARIANTS}
    text = render("claims.md.j2", claims=judged, variants=VARIANTS, what=VARIANT_CHANGES,
                  worst_kept=worst_kept, e_ratio=e_ratio, effort_bound=EFFORT_BOUND_NM,
                  torque_limits=sections.TORQUE_LIMITS, scaled=scaled,
                  shaped_limited=(limited or {}).get("initial_out_of_bound", {}).get(
                      "ppc_shaped"))
    return judged, text.rstrip("\n").split("\n")


#: what each of the PC's named variants changes, as the report says it
VARIANT_CHANGES = {"ppc_deadzone": "ξ held while |e2| ≤ 0.05 rad/s",
                   "ppc_limited": "u and ξ̇ scaled so that |N|Λ2h ≤ 0.3 kg·m²",
                   "ppc_shaped": "the reference blended from q(0) to x_d over Ts"}


def set2_start() -> tuple[float, float]:
    """(Lambda1(0), xi_dot(0)) of the paper's PC at Set2's first sample (scenario 4)."""
    r = resolve(load_scenario(SCENARIO_DIR / "initial_out_of_bound.yaml"), controllers=["ppc"],
                output_dir="/tmp/unused")
    law = make_law("ppc", r.gains["ppc"], r.trajectory)
    law.update(0.0, r.initial.q, r.initial.qd)
    return law.virtual_control(0.0, r.initial.q, r.initial.qd).Lambda1, law.memory.xi_dot


def adaptive_extremes(mcap: Path) -> tuple[float, float]:
    """(max kappa_hat, max |xi|) of a PC recording."""
    topic = "/ppc_controller/diagnostics"
    d = read_tapes(mcap, [], diagnostics=(topic,))[topic]
    kappa_hat, xi = d.column("kappa_hat"), d.column("xi")
    ok = kappa_hat[~np.isnan(kappa_hat)]
    return float(ok.max()) if ok.size else math.nan, float(abs(xi).max())


def _scenario_names(text: str) -> list[str]:
    """An argparse type: comma-separated scenarios of the report (:data:`SCENARIOS`)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in SCENARIOS]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"not a scenario of the report: "
                                         f"{', '.join(unknown) or repr(text)} (choose from "
                                         f"{', '.join(SCENARIOS)})")
    return names


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    ap = Parser(prog="paper.py", description=command.summary(__doc__))
    ap.add_argument("--out", type=Path, default=Path("report"))
    ap.add_argument("--backend", choices=BACKENDS, default="inprocess")
    ap.add_argument("--jobs", type=whole(1, 64, "a whole number"), default=2)
    ap.add_argument("--duration", type=number(0.0, 1e7, "a horizon [s]", low_open=True),
                    help="override every horizon (quick looks only; longer than the "
                         "scenarios' settling time Ts, which the report judges after)")
    ap.add_argument("--cross-check-s", type=number(0.0, 1e4, "a horizon [s]", low_open=True),
                    default=CROSS_CHECK_S,
                    help="horizon of the process-graph cross-check of scenario 'fault' with "
                         "its faults moved to 2 s and 3 s")
    ap.add_argument("--only", type=_scenario_names,
                    help="comma-separated scenarios to run; the others' summaries are read "
                         "from OUT")
    ap.add_argument("--sweeps", action="store_true",
                    help="also run the sweeps and experiments again, at their full horizons "
                         "(else the report quotes their results in OUT/sweeps)")
    ap.add_argument("--no-sweeps", action="store_true", help=argparse.SUPPRESS)   # the default
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite report.md from the summaries and recordings already in OUT")
    return ap.parse_args(argv)


def _kept(out: Path, names: list[str], why: str) -> None:
    """Refused, naming the first missing file, unless ``out`` holds the summary and the PC's
    recording of each scenario of ``names`` (what the report reads of a scenario not run)."""
    for name in names:
        for f in (out / "summaries" / f"{name}.json", out / "runs" / name / "ppc.mcap"):
            if not f.is_file():
                raise Refused(f"{why}: {f} is missing (the report reads it of each scenario "
                              f"it does not run): --out the folder of a whole reproduction")


@command.boundary
def main(argv: list[str] | None = None) -> int:
    started = time.monotonic()
    args = _arguments(argv)
    if args.report_only:
        _kept(args.out, SCENARIOS, "--report-only")
        summaries = {n: json.loads((args.out / "summaries" / f"{n}.json").read_text())
                     for n in SCENARIOS}
        adaptive = {n: adaptive_extremes(args.out / "runs" / n / "ppc.mcap") for n in SCENARIOS}
        write_report(args.out, summaries, adaptive, args)
        return 0
    only = args.only or SCENARIOS
    _kept(args.out, [n for n in SCENARIOS if n not in only], f"--only {','.join(only)}")
    names = [name for name in SCENARIOS if name in only]
    runs = tuple(resolve(load_scenario(SCENARIO_DIR / f"{name}.yaml"), duration_s=args.duration,
                         output_dir=str(args.out / "runs" / name), controllers=ORDER)
                 for name in names)
    problem = ends_before_ts(args.duration, {r.name: r.bound for r in runs})
    if problem:
        raise Refused(problem)
    preflight.require(preflight.Needs(runs=runs, backend=args.backend))
    console = command.console()
    folder = OutputFolder(args.out)
    folder.kept = True                             # the report's folder stays
    prepare_runs(args.out)
    summaries, adaptive = {}, {}
    runs_cpu: list[float] = []        # each run worker's run's compute (not the cross-check's)
    leases = [lease_domain() for _ in range(max(1, args.jobs))]
    scorer, scoring = ThreadPoolExecutor(1, "scoring"), []
    # in-process runs go to a pool of run workers that live through the whole reproduction, so
    # that each does its start-up (numba's registries, the kernels from the cache: ~0.7 s) once,
    # not once per run; the same record() the inprocess backend's process calls
    pool = (ProcessPoolExecutor(max(1, args.jobs), mp_context=multiprocessing.get_context("spawn"),
                                initializer=process.worker_started, initargs=(True,))
            if args.backend == "inprocess" else None)
    try:
        for name in SCENARIOS:
            if name not in only:
                summaries[name] = json.loads((args.out / "summaries" / f"{name}.json").read_text())
                adaptive[name] = adaptive_extremes(args.out / "runs" / name / "ppc.mcap")
        # every scenario's runs queued at once: the workers never wait between scenarios (the
        # pool starts its workers as the first runs come; a Ctrl-C while one starts is this
        # process's alone)
        with process.spawning():
            queued = [_submit(pool, r) for r in runs] if pool is not None else []
        for i, (name, r) in enumerate(zip(names, runs)):
            out = Path(r.output_dir)
            if pool is not None:
                ran = _run_in_pool(queued[i], r, out, console)
            else:
                ran = _Ran(run_all(r, out, args.backend, leases, console))
            runs_cpu += ran.cpu_s
            _completed(ran.outcomes)
            # scored (figures drawn in the pool) while the next scenario runs
            scoring.append(scorer.submit(_score, name, ran, out, args.out, summaries,
                                         adaptive, console, pool))
        xcheck = resolve(cross_check_scenario(), controllers=["ppc"],
                         duration_s=args.cross_check_s,
                         output_dir=str(args.out / "runs" / "xcheck"))
        same = _cross_check(xcheck, args.backend, leases, console)
        for future in scoring:
            future.result()()                  # scored; then its figures, once drawn
        identical = same["processes"] == same[args.backend]
        (args.out / "summaries" / "cross_check.json").write_text(json.dumps(
            {"scenario": "fault", "controller": "ppc", "duration_s": args.cross_check_s,
             "fault_onsets_s": CROSS_CHECK_ONSETS, "backends": ["processes", args.backend],
             "joint_states_identical": identical}))
        if args.sweeps:
            run_sweeps(args.out / "sweeps", args.jobs, console)
    finally:
        scorer.shutdown(wait=True)
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        for lease in leases:
            lease.close()
        folder.close()
    summaries = {n: summaries[n] for n in SCENARIOS}       # in the table's order
    write_report(args.out, summaries, adaptive, args)
    console.print(escape(f"report: {args.out / 'report.md'}"))
    if runs_cpu:                       # measured by the run workers (the inprocess backend)
        wall, cpu = time.monotonic() - started, sum(runs_cpu)
        console.print(escape(f"the {len(runs_cpu)} runs' compute: {cpu:.1f} CPU-s (each run's "
                             f"process time in its worker, recording included); this command: "
                             f"{wall:.1f} s wall, {wall / cpu:.2f} of it"), highlight=False)
    return 0


def _cross_check(r, backend: str, leases: list, console: Console) -> dict:
    """The cross-check: ``r`` (:func:`cross_check_scenario`) through the process graph and
    through ``backend``; each one's /joint_states (stamps, positions, velocities) as bytes."""
    same = {}
    for b in ("processes", backend):
        (outcome,) = _completed(run_all(r, Path(r.output_dir) / b, b, leases[:1], console))
        t = read_tapes(outcome.mcap, ["/joint_states"])["/joint_states"]
        same[b] = (t.t_ns.tobytes(), t.position.tobytes(), t.velocity.tobytes())
    return same


def _record_one(r, controller: str, mcap: str):
    """One in-process run in a pool worker, scored there as it is recorded (``record``'s
    ``scored``: the Run that reading the file back would give): (status, wall seconds,
    message, the :class:`Run` or None (the scoring then reads the file and says why), the
    PC's :func:`adaptive_extremes` or None, the run's compute: the worker's process time
    [CPU-s], all its threads, from the start of the run to its recording closed and scored)."""
    scored: list = []
    cpu0 = time.process_time()
    try:
        status, wall = record(r, controller, Path(mcap), scored=scored)
    except ValueError as err:            # the fault model failed: the recording is closed
        return Outcome.FAILED, 0.0, str(err), None, None, time.process_time() - cpu0
    cpu = time.process_time() - cpu0
    # the messages the inprocess backend's process ends with (its Ended status)
    message = "done" if status == Outcome.COMPLETED else f"{status} (see {mcap})"
    try:
        extremes = adaptive_extremes(Path(mcap)) if controller == "ppc" else None
    except UNREADABLE:
        extremes = None
    return status, wall, message, (scored or [None])[0], extremes, cpu


@dataclasses.dataclass
class _Ran:
    """A scenario's runs: their outcomes, what the run workers read of them (recording ->
    Run), the PC's adaptive extremes (None: read here) and each run's compute as its run
    worker measured it (:func:`_record_one`; none for a graph backend's runs)."""

    outcomes: list
    loaded: dict = dataclasses.field(default_factory=dict)
    extremes: tuple | None = None
    cpu_s: list = dataclasses.field(default_factory=list)


def _submit(pool, r) -> dict:
    """Every controller of ``r`` handed to the run workers (the long ones first); their
    futures by controller."""
    out = Path(r.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {c: pool.submit(_record_one, r.only(c), c, str(recording_path(out, c)))
            for c in started_first(r.controllers)}


def _run_in_pool(futures: dict, r, out: Path, console: Console) -> _Ran:
    """The runs of ``r`` handed to the run workers (:func:`_submit`), as they end, in
    controller order."""
    ran = _Ran([])
    for c in r.controllers:
        status, wall, message, run, extremes, cpu = futures[c].result()
        ran.cpu_s.append(cpu)
        console.print(escape(f"{label(c)}: {status} in {wall:.1f} s (in-process run worker)"),
                      highlight=False)
        ran.outcomes.append(RunOutcome(c, recording_path(out, c), status, wall, message))
        if run is not None:
            ran.loaded[recording_path(out, c)] = run
        if c == "ppc":
            ran.extremes = extremes
    return ran


def _score(name: str, ran: _Ran, out: Path, report: Path, summaries: dict,
           adaptive: dict, console: Console, pool=None):
    """Score scenario ``name``'s runs in ``out`` (those read where they ran as they were
    read): its summary into ``report``, and its figures, drawn here or, with ``pool``, by its
    workers after the runs queued before them; what copies the figures into ``report``
    once they are drawn (call it at the end)."""
    summaries[name] = score_recordings(ran.outcomes, out, plots=pool is None, console=console,
                                       loaded=ran.loaded)
    bad = unscored(summaries[name])
    if bad:                     # the report would speak of runs it cannot read
        raise Failed(f"scenario {name}: not scored: {'; '.join(bad)}")
    (report / "summaries").mkdir(exist_ok=True)
    (report / "summaries" / f"{name}.json").write_text(json.dumps(summaries[name], indent=2))
    adaptive[name] = ran.extremes or adaptive_extremes(out / "ppc.mcap")
    drawing = None if pool is None else pool.submit(
        scenario_figures, summaries[name]["scenario"],
        {o.controller: ran.loaded.get(o.mcap) or load_run(o.mcap) for o in ran.outcomes}, out)

    def copied() -> None:
        if drawing is not None:
            drawn = drawing.result()
            console.print(escape(f"figures: {', '.join(str(f) for f in drawn)}"))
        figs = report / "figures"
        figs.mkdir(parents=True, exist_ok=True)
        for png in out.glob("*.png"):
            shutil.copy(png, figs / png.name)
    return copied


def cross_check_scenario():
    """Scenario 2 with its fault onsets at :data:`CROSS_CHECK_ONSETS`."""
    s = load_scenario(SCENARIO_DIR / "fault.yaml")
    joints = {}
    for j in ("joint_1", "joint_2", "joint_3"):
        jf = getattr(s.faults, j)
        joints[j] = dataclasses.replace(jf, **{
            stage: dataclasses.replace(getattr(jf, stage), start_s=t)
            for stage, t in CROSS_CHECK_ONSETS.items() if getattr(jf, stage) is not None})
    return dataclasses.replace(s, faults=dataclasses.replace(s.faults, **joints))


def run_sweeps(out: Path, workers: int, console: Console) -> None:
    """Every sweep, study and experiment the report reads, at their default horizons, into
    ``out``; the same-budget tuning (``scenarios/tune.py``) into ``out``/../tuning before the
    runs with its gains. Each is its own command, run as a user would run it."""
    here = Path(__file__).resolve().parent
    kinds = ["severity", "montecarlo", "search", "horizon", "sensors", "sensor_montecarlo",
             *[k for k in STUDIES if not k.startswith("tuned")]]
    common = ["--out", str(out), "--workers", str(workers)]
    tuning = out.parent / "tuning"
    steps = ([(f"sweep {kind}", [str(here / "sweep.py"), kind, *common]) for kind in kinds]
             + [("experiments", ["-m", "scenarios.analysis.experiments", *common]),
                ("tuning", [str(here / "tune.py"), "--out", str(tuning), "--workers",
                            str(workers)])]
             + [(f"sweep {kind}", [str(here / "sweep.py"), kind, *common, "--tuning",
                                   str(tuning / "tuned.json")])
                for kind in ("tuned", "tuned_envelope")])
    for what, argv in steps:
        console.print(escape(f"{what} ..."))
        code = subprocess.run([sys.executable, *argv]).returncode
        if code == command.INTERRUPTED or code == -signal.SIGINT:
            raise KeyboardInterrupt
        if code != 0:
            raise SystemExit(f"paper.py: {what} failed (exit code {code})")


def _completed(outcomes: list) -> list:
    """The outcomes, if every run ended by itself (completed or diverged); else SystemExit."""
    bad = [o for o in outcomes if not Outcome(o.status).ended_by_itself]
    if bad:
        raise SystemExit(f"paper.py: {bad[0].controller} {bad[0].status}: {bad[0].message}")
    return outcomes


def write_report(out: Path, summaries: dict, adaptive: dict, args) -> None:
    """OUT/report.md (``templates/report.md.j2``), OUT/claims.json and OUT/findings.md (every
    claim judged, ``templates/findings.md.j2``) from the summaries of this run (the cross-check's from OUT/summaries/cross_check.json)."""
    cross = json.loads((out / "summaries" / "cross_check.json").read_text())
    sweeps = out / "sweeps"
    limited_table, limited = sections.torque_limited(summaries, sweeps)
    parts = [limited_table, sections.continuous_limit(sweeps), sections.rates(sweeps),
             sections.envelope(sweeps),
             sections.inertia_sensitivity(summaries, sweeps),
             sections.tuned(summaries, sweeps, out / "tuning"),
             sections.benchmarks(summaries, sweeps), sections.why_differ(sweeps),
             sections.unknown_direction(summaries, sweeps),
             sections.long_horizon(summaries, sweeps, adaptive),
             sections.severity_and_montecarlo(sweeps), sections.sensors(sweeps)]
    stated = {k: c for part in parts for k, c in part.claims.items()}
    judged, claim_lines = claims(summaries, adaptive, limited,
                                 stated.get("no_gain_scale_destabilises"))
    judged |= stated
    write_claims(out / "claims.json", judged)
    (out / "findings.md").write_text(render("findings.md.j2", claims=judged, shown=FINDINGS_SHOWN))
    figures = {name: [k for k in FIGURE_KINDS
                      if (out / "figures" / f"{name}_{k}.png").exists()] for name in SCENARIOS}
    text = render("report.md.j2", backend=args.backend, horizon=args.duration or 60.0,
                  cross=cross, onsets=cross.get("fault_onsets_s"),
                  table2="\n".join(table2(summaries)), claims="\n".join(claim_lines),
                  sections="".join(p.text for p in parts).rstrip("\n") + "\n", figures=figures)
    (out / "report.md").write_text(text)


if __name__ == "__main__":
    sys.exit(main())
