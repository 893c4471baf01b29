"""Run a scenario and score it: ``python scenarios/run.py SCENARIO [options]``.

SCENARIO is a path or a name in ``scenarios/`` (``fault``, ``fault.yaml``). Every listed
controller runs as a ROS 2 graph (plant, controller, fault injector, recorder) on a private
ROS_DOMAIN_ID, localhost only, in one process (``composed``, the default) or three
(``processes``), or as the compiled closed loop without DDS (``inprocess``); one MCAP per
controller, then the comparison table, ``summary.json`` and the figures in the output folder.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys

from scenarios import command

command.start()                                 # before the imports that start numpy and numba
from pathlib import Path

from rich.console import Console

from ppc_controller_node.laws import LAWS
from graph_common import compiling
from graph_common.conventions import Outcome
from scenarios import preflight
from scenarios.backends._domain import VALID_DOMAINS, DomainBusy, chosen_domain
from scenarios.backends.orchestrator import BACKENDS
from scenarios.command import INTERRUPTED, Parser, PipeSafe, REFUSED, Refused, escape, refuse, whole
from scenarios.config import (MAX_SAMPLES, MAX_STEPS, ScenarioError, find_scenario,
                              load_scenario, resolve)
from scenarios.jobs import (STOP_SIGNALS, Interrupted, OutputFolder, controller_list,
                            default_jobs, domains, in_order, prepare_runs, refuse_foreign, run_all,
                            stop_once)
from scenarios.analysis.summary import interrupted_summary, score_recordings, unscored


_jobs = whole(1, 64, "a whole number")
_port = whole(1, 65535, "a port number")
_domain = whole(VALID_DOMAINS.start, VALID_DOMAINS.stop - 1, "a ROS domain id")
_rtf = command.number(0.0, 1e6, low_open=True)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = Parser(prog="run.py", description=command.summary(__doc__))
    ap.add_argument("scenario", nargs="?", help="scenario file, or its name in scenarios/")
    ap.add_argument("--controllers", type=controller_list,
                    help=f"comma-separated subset of {','.join(LAWS)}, or plug-in laws as "
                         "module:Class (default: the file's)")
    ap.add_argument("--duration", type=float, help="override duration_s [s]")
    ap.add_argument("--out", help="output folder (default: the file's output_dir)")
    ap.add_argument("--seed", type=int, help="override the scenario seed")
    ap.add_argument("--backend", choices=BACKENDS, default="composed",
                    help="composed (default: one process, real DDS, visible to the ros2 CLI), "
                         "processes (controller, injector, plant + recorder in three OS processes), "
                         "inprocess (compiled loop, no DDS, fastest)")
    ap.add_argument("--allow-large", action="store_true",
                    help=f"run even above the size bound of a run ({MAX_SAMPLES:.0e} samples "
                         f"or {MAX_STEPS:.0e} plant steps per controller)")
    ap.add_argument("--jobs", type=_jobs, default=default_jobs(),
                    help="controllers run concurrently, each on its own ROS domain (default: "
                         "cores + 1, at most 3); results are identical to a sequential run")
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    ap.add_argument("--live", type=_port, nargs="?", const=8765, metavar="PORT",
                    help="serve the run to the Foxglove app over the Foxglove WebSocket protocol "
                         "(default port 8765; one run at a time)")
    ap.add_argument("--domain", type=_domain, metavar="N",
                    help="run the graph on ROS domain N (default: an exported ROS_DOMAIN_ID, "
                         "else a free one, printed); one run at a time on it")
    ap.add_argument("--rtf", type=_rtf, default=0.0, metavar="X",
                    help="pace the run to X simulated seconds per wall-clock second (1: real "
                         "time, for watching); the samples are the same as unpaced")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace files in the output folder that no run of this project wrote "
                         "(a summary.json, recording or figure of another tool or person)")
    ap.add_argument("--check", action="store_true",
                    help="answer every start-up check (with SCENARIO: for its runs too) and exit")
    args = ap.parse_args(argv)
    if args.scenario is None and not args.check:
        ap.error("the following arguments are required: scenario")
    return args


def _resolved(args: argparse.Namespace):
    """The scenario file's path and the scenario resolved with the command line's overrides;
    Refused (or ScenarioError) naming the file and the key at fault."""
    path = find_scenario(args.scenario)
    s = load_scenario(path)
    try:
        return path, resolve(s, controllers=args.controllers, duration_s=args.duration,
                             output_dir=args.out, seed=args.seed, allow_large=args.allow_large)
    except ScenarioError as err:                   # a key of the file, or an override
        raise Refused(f"{path}: {err}") from None


def _chosen(args: argparse.Namespace) -> tuple[int, str] | None:
    """The domain the user chose for the graph and where from (``--domain``, an exported
    ROS_DOMAIN_ID), None when one is leased (and for ``inprocess``, which has no graph);
    Refused naming a ROS_DOMAIN_ID that is no domain id."""
    if args.backend == "inprocess":
        return None
    try:
        return chosen_domain(dict(os.environ), args.domain)
    except ValueError as err:
        raise Refused(err) from None


def _needs(args: argparse.Namespace, runs: tuple, chosen) -> preflight.Needs:
    return preflight.Needs(runs=runs, backend=args.backend, live_port=args.live, rtf=args.rtf,
                           chosen_domain=chosen is not None)


def _show_checks(args: argparse.Namespace) -> int:
    """``--check``: every start-up check with its answer (:func:`preflight.show`)."""
    runs = (_resolved(args)[1],) if args.scenario else ()
    return preflight.show(_needs(args, runs, _chosen(args)))


def _announce(console: Console, r, path: Path, backend: str, leases: list, jobs: int,
              whose: str, live: int | None, rtf: float) -> None:
    """The lines a run starts with: the scenario, the backend and where to look at it."""
    out = Path(r.output_dir)
    console.print(f"scenario [bold]{escape(r.name)}[/] ({escape(str(path))}): "
                  f"{len(r.controllers)} run(s) of {r.duration_s:g} s at "
                  f"{r.control_rate_hz:g} Hz, {jobs} at a time -> {escape(str(out))}/")
    if backend == "inprocess":
        console.print("backend inprocess: no ROS graph (cores stepped directly, same MCAP)")
    else:
        ids = ", ".join(str(lease.domain_id) for lease in leases)
        console.print(f"backend {backend}: ROS graph on ROS_DOMAIN_ID={ids}{whose}, "
                      f"localhost only. Inspect it with:\n  ROS_DOMAIN_ID={leases[0].domain_id} "
                      f"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ros2 topic list",
                      highlight=False)
    if live is not None:
        console.print(f"live: connect the Foxglove app to ws://127.0.0.1:{live} (Open "
                      "connection → Foxglove WebSocket), one controller after the other"
                      + (f", paced at {rtf:g}× real time" if rtf else
                         "; add --rtf 1 to watch at real time"), highlight=False)


def _ended(console: Console, outcomes: list, code: int) -> int:
    """The failures and stops of ``outcomes`` said; the exit code (130 stays, 1 for a failed
    or stopped run, else ``code``)."""
    failed = [o for o in outcomes if o.status == Outcome.FAILED]
    for o in failed:
        console.print(f"[bold red]run failed:[/] {escape(o.message)}", highlight=False)
    stopped = [o for o in outcomes if o.status == Outcome.INTERRUPTED]
    if code == INTERRUPTED:
        console.print("[bold red]interrupted[/]: every node was stopped")
    elif failed or stopped:          # stopped: a node's process got a signal from elsewhere
        for o in stopped:
            console.print(f"[bold red]run interrupted:[/] {escape(o.controller)}: "
                          f"{escape(o.message or 'a node process was stopped by a signal')}",
                          highlight=False)
        code = 1
    return code


def _run(args: argparse.Namespace, r, out: Path, leases: list, live, console: Console) -> int:
    """Every run of ``r`` (``live``: the live view's held socket), then the score; the exit
    code."""
    code = 0
    try:
        outcomes = run_all(r, out, args.backend, leases, console, live, args.rtf)
    except compiling.CacheFull as err:             # before any run started
        return refuse(err)
    except Interrupted as err:
        outcomes, code = err.outcomes, INTERRUPTED
    except KeyboardInterrupt:                      # before any run started
        outcomes, code = in_order(r, out, {}), INTERRUPTED
    code = _ended(console, outcomes, code)
    for sig in STOP_SIGNALS:                       # the summary is written whatever comes
        signal.signal(sig, signal.SIG_IGN)
    if code == INTERRUPTED:                        # stopped: out at once, scored later
        interrupted_summary(r.name, outcomes, out, console)
    else:
        bad = unscored(score_recordings(outcomes, out, plots=not args.no_plots and code == 0,
                                        console=console))
        if bad and code == 0:                      # a run whose recording was not scored
            console.print(f"[bold red]not scored:[/] {escape('; '.join(bad))}", highlight=False)
            code = 1
    for o in outcomes:
        if o.mcap.is_file():
            console.print(f"recording: {escape(str(o.mcap))}"
                          + (" (recovered)" if o.recovered else ""), highlight=False)
    return code


@command.boundary
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if not isinstance(sys.stdout, PipeSafe):
        sys.stdout = PipeSafe(sys.stdout)
    console = command.console(sys.stdout)
    if args.check:
        return _show_checks(args)
    path, r = _resolved(args)
    chosen = _chosen(args)
    preflight.require(_needs(args, (r,), chosen))    # before anything is made
    jobs = 1 if args.live is not None else max(1, min(args.jobs, len(r.controllers)))
    try:
        leases, jobs, whose = domains(chosen, jobs)
    except DomainBusy as err:                      # held by another run, or every one is
        raise Refused(err) from None
    out = Path(r.output_dir)
    with OutputFolder(out, leases) as folder, contextlib.ExitStack() as held:
        live = None if args.live is None else held.enter_context(   # bound until the end
            preflight.hold_live_port(args.live))
        if not args.overwrite:
            refuse_foreign(r, out)
        prepare_runs(out)
        for sig in STOP_SIGNALS:                   # a closed terminal stops as SIGTERM does
            signal.signal(sig, stop_once)
        _announce(console, r, path, args.backend, leases, jobs, whose, args.live, args.rtf)
        code = _run(args, r, out, leases, live, console)
        folder.kept = code != REFUSED              # refused: nothing of it is left
    return code


if __name__ == "__main__":
    sys.exit(main())
