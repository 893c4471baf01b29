"""Running a scenario's controllers: the library ``run.py`` and ``paper.py`` share.

:func:`run_all` runs every controller of a resolved scenario, a few at a time, each on a ROS
domain of its own (or in-process), with a progress display, and gives the outcomes in the
scenario's order; :func:`warm_up` loads (or the first time compiles) every kernel before.
:func:`domains` holds the domains: the user's choice alone, or free ones;
:class:`OutputFolder` holds the output folder.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

from mcap.reader import make_reader
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from ppc_controller_node.laws import LAWS, check_law, label
from graph_common import compiling
from graph_common.conventions import Outcome
from scenarios.backends._domain import FolderBusy, hold_domain, lease_domain, lock_folder
from scenarios.backends._warm import compile_beside, warm_up as load_kernels
from scenarios.backends.orchestrator import (CANCEL, RunFailed, RunOutcome, file_stem,
                                             recording_path, run_one)
from scenarios.command import Refused, escape, os_error_line
from scenarios.config import Resolved


def controller_list(text: str) -> list[str]:
    """An argparse type: comma-separated controllers, each a shipped law or a plug-in law's
    ``module:Class`` that can be made (:func:`~ppc_controller_node.laws.check_law`)."""
    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"no controller named; choose from {','.join(LAWS)}, "
                                         "or name a plug-in law as module:Class")
    for c in names:
        try:
            check_law(c)
        except ValueError as err:         # why, as the law's own module says it
            raise argparse.ArgumentTypeError(str(err)) from None
    return names


#: What stops every run: Ctrl-C, SIGTERM, and a terminal that closes.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def stop_once(*_) -> None:
    """A stop signal: every run is stopped (a KeyboardInterrupt in the main thread), once; a
    second one while they stop (Ctrl-C pressed twice) is ignored, so that no stop is cut
    short inside the thread pool's wait."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    raise KeyboardInterrupt


def domains(chosen: tuple[int, str] | None, jobs: int):
    """The domains of the graph runs, held, how many run at a time, and a note of where the
    domain came from: the user's choice (``chosen``, from
    :func:`~scenarios.backends._domain.chosen_domain`) alone, so one run at a time, or
    ``jobs`` free ones (no note). DomainBusy naming the domain, or that every one is held."""
    if chosen is None:
        leases = []
        try:
            for _ in range(jobs):
                leases.append(lease_domain())
        except BaseException:
            for lease in leases:
                lease.close()
            raise
        return leases, jobs, ""
    return [hold_domain(*chosen)], 1, f" (as {chosen[1]} asks)"


class OutputFolder:
    """A command's output folder ``out``, locked (its ``.run.lock``) while the command writes
    there, with the domains ``leases`` it holds; :meth:`close` (the end of a ``with``) lets
    both go and, while :attr:`kept` is still False (a refused run leaves nothing), removes
    what this command made: the lock file, and the folder. Refused, with the leases let go,
    when another command holds the folder or it cannot be made."""

    def __init__(self, out: Path, leases: list | tuple = ()) -> None:
        self.out, self.leases, self.kept = out, list(leases), False
        self.made = not out.exists()
        self.lock_made = not (out / ".run.lock").exists()
        self.lock = None
        try:
            self.lock = lock_folder(out)
        except (FolderBusy, OSError) as err:
            self.close()
            raise Refused(os_error_line(err) if isinstance(err, OSError) else err) from None

    def __enter__(self) -> OutputFolder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for lease in self.leases:
            lease.close()
        if self.lock is None:
            return
        self.lock.close()
        if self.kept:
            return
        if self.lock_made:
            (self.out / ".run.lock").unlink(missing_ok=True)
        if self.made:
            try:
                self.out.rmdir()
            except OSError:                        # not empty: someone else's files
                pass


#: the figures a scenario's score draws into its folder (``plots.scenario_figures``)
FIGURE_KINDS = ("tracking", "errors", "norm", "control", "pc")
#: the writer every recording of this project names in its MCAP header begins so
LIBRARY = "puma-ppc"


def _our_summary(path: Path) -> bool:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and {"scenario", "status", "runs"} <= set(doc)


def _our_recording(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_header().library.startswith(LIBRARY)
    except Exception:                    # any file the mcap library cannot read a header of
        return False


def refuse_foreign(r: Resolved, out: Path) -> None:
    """Refused naming the files of ``out`` that no run wrote and the runs of ``r`` would
    replace (:func:`foreign_files`): a user's file is never replaced silently."""
    foreign = foreign_files(r, out)
    if foreign:
        names = ", ".join(str(p.relative_to(out)) for p in foreign)
        raise Refused(f"{out}: holds files no run wrote, which this run would replace: "
                      f"{names}; --overwrite replaces them, --out DIR writes elsewhere")


def prepare_runs(out: Path) -> None:
    """Before the first run of a command writing to ``out``: the kernel cache's folder made,
    and a log folder for rcl (``out/logs/ros``) where the environment names none."""
    compiling.prepare_cache()
    if not os.environ.get("HOME") and not (os.environ.get("ROS_LOG_DIR")
                                           or os.environ.get("ROS_HOME")):
        os.environ["ROS_LOG_DIR"] = str(out.absolute() / "logs" / "ros")   # rcl needs one


def foreign_files(r: Resolved, out: Path) -> list[Path]:
    """The files in ``out`` that the runs of ``r`` would replace and that no run of this
    project wrote: a ``summary.json`` that is not a scenario's summary, a recording of
    another writer (or no MCAP), and, beside no summary of ours, a figure of the scenario's
    name or a run's log folder without its run spec."""
    if not out.is_dir():
        return []
    summary = out / "summary.json"
    ours = _our_summary(summary)
    found = [summary] if summary.exists() and not ours else []
    for c in r.controllers:
        mcap = recording_path(out, c)
        if mcap.exists() and not _our_recording(mcap):
            found.append(mcap)
        logs = out / "logs" / file_stem(c)
        if logs.exists() and not ours and not (logs / "run.json").is_file():
            found.append(logs)
    if not ours:
        found += [p for k in FIGURE_KINDS if (p := out / f"{r.name}_{k}.png").exists()]
    return found


def warm_up(r: Resolved, backend: str, console: Console) -> None:
    """Load, or the first time compile, every kernel the runs need, before any run starts; a
    damaged entry of the kernel cache is compiled again, with a note; a cache that cannot take
    a compiled kernel for want of space raises :class:`compiling.CacheFull`."""

    def compile_():
        try:
            return load_kernels(r, r.controllers, loops=backend == "inprocess",
                                helper=lambda units: compile_beside(r, units,
                                                                    backend == "inprocess"))
        except Exception as err:
            full = compiling.cache_full(err)
            if full is not None:
                raise full from None
            raise

    def load():
        # on a thread of its own: a Ctrl-C raised inside numba's compiler (its LLVM callbacks
        # go through ctypes, which drops an exception raised there) would be lost; raised in
        # this wait, it always stops the command, and the compile thread (a daemon) ends with it
        result: list = []

        def compiling_thread() -> None:
            try:
                result.append((compile_(), None))
            except BaseException as err:        # handed to the waiting thread
                result.append((None, err))
        t = threading.Thread(target=compiling_thread, name="compile", daemon=True)
        t.start()
        while t.is_alive():
            t.join(0.1)
        w, err = result[0]
        if err is not None:
            raise err
        return w
    if not compiling.has_compiled_code():
        console.print("compiling the kernels (first run after installation or a change of a "
                      "kernel's source; cached for the runs after it) ...", highlight=False)
    try:
        w = load()
    except Exception as err:
        if isinstance(err, compiling.CacheFull) or not compiling.is_cache_damage(err):
            raise
        console.print(escape(f"the kernel cache has a damaged entry ({type(err).__name__}: "
                             f"{err}): compiling the kernels again ..."))
        compiling.clear_cache()
        w = load()
    if w.compiled:
        console.print(escape(f"compiled {w.compiled} kernels in {w.seconds:.1f} s "
                             f"(cache: {w.cache})"))


def run_all(r: Resolved, out: Path, backend: str, leases: list, console: Console,
            live: socket.socket | None = None, rtf: float = 0.0) -> list[RunOutcome]:
    """Every controller of ``r``, ``len(leases)`` at a time (each job on its own domain); the
    outcomes in controller order. A failed run stops the others ("interrupted"); Ctrl-C
    (KeyboardInterrupt) stops every run, and :class:`Interrupted` is raised once all of them
    are stopped, with their outcomes."""
    warm_up(r, backend, console)
    free = list(leases)
    outcomes: dict[str, RunOutcome] = {}
    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
               TimeElapsedColumn())
    plain = not console.is_terminal     # a log file or a pipe: plain progress lines instead
    with Progress(*columns, console=console, transient=False, disable=plain) as bar:
        tasks = {c: bar.add_task(f"{escape(label(c)):>6}", total=r.duration_s, start=False,
                                 info="queued") for c in r.controllers}

        def one(c: str) -> None:
            lease = free.pop()
            t0 = time.monotonic()
            where = ("in-process" if backend == "inprocess"
                     else f"ROS_DOMAIN_ID={lease.domain_id}")
            bar.start_task(tasks[c])         # elapsed counts from here, not from the command
            bar.update(tasks[c], description=f"{escape(label(c)):>6} ({where})", info="starting")
            console.print(f"{escape(label(c))}: started ({where})", highlight=False)
            shown = [0.0]

            def progress(t_s: float, k: int, n: int) -> None:
                rtf_now = t_s / max(1e-9, time.monotonic() - t0)
                bar.update(tasks[c], completed=t_s,
                           info=f"t={t_s:.2f}/{r.duration_s:g} s  RTF {rtf_now:.3f}")
                if plain and (t_s - shown[0] >= 0.1 * r.duration_s or k == n):
                    shown[0] = t_s
                    print(f"{label(c)}: t={t_s:.2f}/{r.duration_s:g} s ({k}/{n} samples), "
                          f"RTF {rtf_now:.3f}, {time.monotonic() - t0:.1f} s", flush=True)
            try:
                outcomes[c] = run_one(r, c, out, lease.env(), backend, progress, live, rtf)
            except RunFailed as err:
                outcomes[c] = err.outcome
                bar.update(tasks[c], info=err.outcome.status)
                bar.stop_task(tasks[c])
                if err.outcome.status == Outcome.FAILED:
                    CANCEL.set()          # a failed job stops the others too
                return
            except Exception as err:      # the orchestrator's own failure: said, never lost
                outcomes[c] = RunOutcome(c, recording_path(out, c), Outcome.FAILED,
                                         time.monotonic() - t0,
                                         f"not run: {type(err).__name__}: {err}")
                bar.stop_task(tasks[c])
                CANCEL.set()
                return
            finally:
                free.append(lease)
            ended = f"{outcomes[c].status} in {time.monotonic() - t0:.1f} s"
            bar.update(tasks[c], completed=r.duration_s, info=ended)
            bar.stop_task(tasks[c])
            console.print(f"{escape(label(c))}: {ended}", highlight=False)
            if outcomes[c].status == Outcome.DIVERGED:
                console.print(f"  {escape(label(c))}: {escape(outcomes[c].message)}",
                              highlight=False)

        with ThreadPoolExecutor(max_workers=len(leases)) as pool:
            futures = [pool.submit(one, c) for c in started_first(r.controllers)]
            try:
                wait(futures)
            except KeyboardInterrupt:          # Ctrl-C / SIGTERM: stop every run, then report
                CANCEL.set()
                pool.shutdown(wait=True)
                raise Interrupted(in_order(r, out, outcomes)) from None
            except BaseException:
                CANCEL.set()
                pool.shutdown(wait=True)
                raise
    return in_order(r, out, outcomes)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during :func:`run_all`, raised once every run is stopped;
    ``outcomes``: every run's, in controller order."""

    def __init__(self, outcomes: list[RunOutcome]) -> None:
        super().__init__(Outcome.INTERRUPTED)
        self.outcomes = outcomes


def default_jobs() -> int:
    """Runs at a time by default: one more than the cores, at most 3. A run of the graph keeps
    one core busy and waits on DDS between samples; a third job on two cores fills those waits,
    and five controllers then run in two rounds, not three."""
    return max(1, min(3, (os.cpu_count() or 1) + 1))


def started_first(controllers) -> list[str]:
    """The order runs start in: the PC first (its runs are the longest in the graph, so it
    must not be the one left alone in a last round), then the rest as given.
    Only the order of starting; results and tables keep the scenario's order."""
    return sorted(controllers, key=lambda c: c != "ppc")


def in_order(r: Resolved, out: Path, outcomes: dict[str, RunOutcome]) -> list[RunOutcome]:
    """Outcomes in controller order; a run never started counts as interrupted."""
    return [outcomes.get(c) or RunOutcome(c, recording_path(out, c), Outcome.INTERRUPTED, 0.0,
                                          "not started")
            for c in r.controllers]
