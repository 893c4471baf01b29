"""The two ends every command shares (``run.py``, ``score.py``, ``paper.py``, ``sweep.py``,
``tune.py``, the experiments): :func:`start`, its first step, and :func:`boundary`, around its
``main``.

The promise, the same for each: a bad input or an environment the command cannot work in is
one line on stderr naming it (``error: …``), exit code :data:`REFUSED` (2), and nothing
half-made; Ctrl-C (or SIGTERM, a closed terminal) is one line, exit code :data:`INTERRUPTED`
(130); anything else is a bug of the project's and keeps its traceback.

This module imports the standard library and :mod:`graph_common.process` and
:mod:`graph_common.schema` only (no numpy, numba or rclpy): :func:`start` runs before the
imports that start them.
"""
from __future__ import annotations

import argparse
import functools
import importlib.metadata
import importlib.util
import math
import os
import signal
import sys
import typing
from pathlib import Path

from graph_common.process import adopt_orphans, exit_now, libraries_problem
from graph_common.schema import SchemaError

#: A refused input or environment.
REFUSED = 2
#: The exit code of a command that did its job but for a part it names (:class:`Failed`).
FAILED = 1
#: Stopped by Ctrl-C, SIGTERM or SIGHUP (128 + SIGINT, as a shell reports it).
INTERRUPTED = 128 + signal.SIGINT

#: The modules the commands import from installed distributions, with each one's
#: distribution: a file of the same name earlier on ``sys.path`` (a ``yaml.py`` in the current
#: folder or on PYTHONPATH) would be imported instead.
INSTALLED_MODULES = {"yaml": "pyyaml", "numpy": "numpy", "numba": "numba", "scipy": "scipy",
                     "mcap": "mcap", "mcap_ros2": "mcap-ros2-support", "rich": "rich",
                     "matplotlib": "matplotlib", "websockets": "websockets",
                     "zstandard": "zstandard", "llvmlite": "llvmlite"}


def whole(lo: int, hi: int, what: str):
    """An argparse type: a whole number in [lo, hi], refused naming ``what`` it expected."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not lo <= n <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {n}")
        return n
    return parse


def number(lo: float, hi: float, what: str = "a number", low_open: bool = False):
    """An argparse type: a finite number in [lo, hi] (``low_open``: in (lo, hi]), refused
    naming ``what`` it expected."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (math.isfinite(x) and (lo < x if low_open else lo <= x) and x <= hi):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if low_open else '>='} {lo:g} and <= {hi:g}, got {text}")
        return x
    return parse


def numbers(lo: float, hi: float, what: str = "numbers"):
    """An argparse type: one or more comma-separated finite numbers in [lo, hi], as a list."""
    one = number(lo, hi)

    def parse(text: str) -> list[float]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}")
        try:
            return [one(t) for t in items]
        except argparse.ArgumentTypeError as err:
            raise argparse.ArgumentTypeError(f"{what}: {err}") from None
    return parse


def console(file=None):
    """The console a command prints on (rich): as wide as the terminal, or 160 columns when
    stdout is not one; no emoji codes, no highlighting and no wrapping of a line (a path is
    never cut in two), so that a name or path prints as it is (markup in a line is escaped
    where a value is put in it: ``rich.markup.escape``)."""
    from rich.console import Console       # rich loads after start(), with the libraries
    out = file or sys.stdout
    return Console(file=out, width=None if out.isatty() else 160, emoji=False, highlight=False,
                   soft_wrap=True)


class PipeSafe:
    """stdout that outlives its reader: once a write fails (the pipe was closed, ``run.py … |
    head``; the disk under a redirected stdout is full, ``> /dev/full``), what follows is
    dropped, with a line on stderr unless the reader just left, and the run goes on to its
    summary."""

    def __init__(self, stream) -> None:
        self._stream = stream
        self.closed_by_reader = False

    def write(self, text: str) -> int:
        if not self.closed_by_reader:
            try:
                return self._stream.write(text)
            except (OSError, ValueError) as err:
                self._drop(err)
        return len(text)

    def flush(self) -> None:
        if not self.closed_by_reader:
            try:
                self._stream.flush()
            except (OSError, ValueError) as err:
                self._drop(err)

    def _drop(self, err: Exception) -> None:
        self.closed_by_reader = True
        if isinstance(err, OSError) and not isinstance(err, BrokenPipeError):
            print(f"note: stdout cannot be written ({err.strerror or err}): the run goes on "
                  "without it, its summary is in the output folder", file=sys.stderr)
        try:                                    # the interpreter's last flush must not fail
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
        except OSError:
            pass

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def summary(doc: str | None) -> str:
    """The first paragraph of a command's module docstring ``doc``, on one line: its --help
    description (a whole sentence, not the docstring's first line)."""
    return " ".join((doc or "").strip().split("\n\n")[0].split())


class Parser(argparse.ArgumentParser):
    """argparse, with a refusal as :class:`Refused` (one line, no usage block, exit 2 at the
    :func:`boundary`)."""

    def error(self, message: str) -> typing.NoReturn:
        raise Refused(f"{self.prog}: {message} (see --help)")


class Failed(Exception):
    """A command that did what it could but not all of it (a recording it could not score):
    one line naming what failed, exit :data:`FAILED`; what it could do is written."""


class Refused(Exception):
    """A bad input or an environment the command cannot work in; ``str()`` is the whole
    user-facing line, without ``error:``."""


def visible(text: object) -> str:
    """``text`` as one line that shows what it is: its lines joined by a space, and every
    other character that is not printable (a tab, a terminal's escape sequence, a carriage
    return in a path) shown as its Python escape (``\\t``, ``\\x1b``)."""
    line = " ".join(part.strip() for part in str(text).split("\n") if part.strip())
    if line.isprintable():
        return line
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in line)


def escape(text: object) -> str:
    """``text`` for the console: :func:`visible`, its rich markup escaped (what a name or a
    path put into a printed line goes through)."""
    from rich.markup import escape as markup   # rich loads after start(), with the libraries
    return markup(visible(text))


def refuse(err: Exception | str) -> int:
    """``err`` as one line on stderr (``error: …``, :func:`visible`); :data:`REFUSED`."""
    print(f"error: {visible(err)}", file=sys.stderr, flush=True)
    return REFUSED


def os_error_line(err: OSError) -> str:
    """An OSError as one line naming the file it was about: ``PATH: No space left on device``."""
    what = err.strerror or str(err)
    names = [n for n in (err.filename, err.filename2) if n is not None]
    return f"{' -> '.join(map(str, names))}: {what}" if names else what


def shadowed_module() -> str | None:
    """A module of :data:`INSTALLED_MODULES` that a file of the same name outside its
    distribution would replace when imported, in one line naming the file, or None. Nothing
    is imported (``importlib.util.find_spec`` of a top-level name only looks)."""
    for name, dist in INSTALLED_MODULES.items():
        try:
            spec = importlib.util.find_spec(name)
            home = Path(importlib.metadata.distribution(dist).locate_file("")).resolve()
        except (ImportError, ValueError, importlib.metadata.PackageNotFoundError):
            continue                      # not installed: the import names it, reinstall
        origin = spec.origin if spec is not None else None
        if origin and origin not in ("built-in", "frozen") and \
                not Path(origin).resolve().is_relative_to(home):
            return (f"{origin} would be imported as the module {name!r} in place of the "
                    f"installed {dist}: rename it, or take its folder off PYTHONPATH and out "
                    f"of the current folder")
    return None


def _uncaught(kind, value, tb) -> None:
    """What escapes before :func:`boundary` is in place (a command's imports, its first
    compilation): Ctrl-C and a failed import of a library are one line; the rest a traceback."""
    if issubclass(kind, KeyboardInterrupt):
        print("interrupted: nothing was run", file=sys.stderr)
        sys.exit(INTERRUPTED)
    if issubclass(kind, ImportError):
        sys.exit(refuse(f"cannot import {value.name or 'a module'} ({value}): reinstall the "
                        f"environment (bash .ci/setup)"))
    sys.__excepthook__(kind, value, tb)


def _standard_streams() -> None:
    """File descriptors 0, 1 and 2 open, on /dev/null where the caller closed one
    (``run.py … >&-``): otherwise the next file opened (a recording) takes its number and
    every line a child writes to it; ``sys.stdout`` and ``sys.stderr`` then exist."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            os.open(os.devnull, os.O_RDWR)          # the lowest free descriptor: this one
    if sys.stdout is None:
        sys.stdout = open(1, "w", closefd=False)
    if sys.stderr is None:
        sys.stderr = open(2, "w", closefd=False)


def start() -> None:
    """A command's first step, before its heavy imports: standard streams open, Ctrl-C and a
    failed import quiet (:func:`_uncaught`), then exit :data:`REFUSED` with one line if a
    module would be shadowed or a library cannot start under this environment
    (:func:`graph_common.process.libraries_problem`), or the current folder is gone."""
    sys.excepthook = _uncaught
    _standard_streams()
    try:
        os.getcwd()            # paths (a scenario, an output folder) are relative to it
    except OSError as err:
        sys.exit(refuse(f"the current folder: {err.strerror} (removed while this shell was "
                        "in it?): cd into a folder that exists"))
    problem = shadowed_module() or libraries_problem()
    if problem:
        sys.exit(refuse(problem))


def _session(p) -> int | None:
    try:
        return os.getsid(p.pid)
    except OSError:
        return None


def _leave(code: int) -> int:
    """The command's end: every process still below it in a session of its own ended (what a
    plug-in law started and left, handed back to the command as their subreaper; its runs
    have ended their own sessions, and the libraries' helpers, multiprocessing's resource
    tracker, end with the command); ``code``. The caller then exits at once
    (:func:`~graph_common.process.exit_now`), so that no thread holds the command's exit."""
    import psutil              # loaded at the end only: start() imports nothing but the stdlib
    try:
        mine = os.getsid(0)
        strays = [p for p in psutil.Process().children(recursive=True) if _session(p) != mine]
        for p in strays:
            try:
                p.kill()
            except psutil.Error:
                pass
        psutil.wait_procs(strays, timeout=5)
    except psutil.Error:
        pass
    return code


def boundary(main):
    """``main(argv) -> int`` with the commands' one error boundary: :class:`Refused`, a
    refused scenario or parameter (:class:`~graph_common.schema.SchemaError`) and an OSError
    (a folder that cannot be written, a full disk) are one line and :data:`REFUSED`;
    KeyboardInterrupt is one line and :data:`INTERRUPTED`; :class:`Failed` one line and
    :data:`FAILED`; ``SystemExit`` passes. Run as a script, the command ends what its runs
    left behind (:func:`_leave`) and then its process, at once."""
    @functools.wraps(main)
    def guarded(argv: list[str] | None = None) -> int:
        # the command's own process (a script's, not a test's or a caller's): what its runs
        # leave behind comes back to it (it is their subreaper), and its end is ours
        own = main.__module__ == "__main__"
        if own:
            adopt_orphans()
        code = _guarded(argv)
        return exit_now(_leave(code)) if own else code

    def _guarded(argv: list[str] | None) -> int:
        # the laws load the kernels (numba): imported when a command runs, not by start()
        from ppc_controller_node.laws import probed
        try:
            with probed():                 # plug-in laws run in their probes, never here
                return main(argv)
        except KeyboardInterrupt:
            for sig in (signal.SIGINT, signal.SIGTERM):       # the line is written whatever
                signal.signal(sig, signal.SIG_IGN)            # comes next
            print("interrupted: stopped before its end; nothing more was written",
                  file=sys.stderr, flush=True)
            return INTERRUPTED
        except (Refused, SchemaError) as err:
            return refuse(err)
        except Failed as err:
            print(f"error: {visible(err)}", file=sys.stderr, flush=True)
            return FAILED
        except OSError as err:
            return refuse(os_error_line(err))
    return guarded
