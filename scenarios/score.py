"""Score recordings: ``python scenarios/score.py FILE.mcap... [--out DIR] [--overwrite]``.

Prints the comparison table, writes ``summary.json`` and the figures into DIR (default:
``rescored/`` beside the first file, so a run's own summary and figures are never replaced);
a DIR that already holds a ``summary.json`` is refused unless ``--overwrite``. Also called at
the end of every ``scenarios/run.py``, which writes into the run's folder.

Exit codes: 0 every file scored; 1 a file could not be scored (damaged, from another tool,
or without a sample after recovery: named in one line, the others scored and written); 2
refused before anything was written (a file that is no recording, one a run is still writing,
an output folder that cannot be written); 130 interrupted.
"""
from __future__ import annotations

import sys
from pathlib import Path

from scenarios import command

command.start()                                 # before the imports that start numpy and numba
from graph_common.conventions import disk_full, disk_full_message
from graph_common.formats.mcap_recover import is_closed, recover
from graph_common.formats.mcap_writer import MAGIC
from scenarios import preflight
from scenarios.analysis.summary import score_recordings, unscored
from scenarios.backends._domain import folder_holder
from scenarios.command import Failed, Parser, Refused
from scenarios.config import folder_problem, not_a_file


@command.boundary
def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="score.py", description=command.summary(__doc__))
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--out", type=Path,
                    help="output folder (default: rescored/ beside the first file)")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace the summary.json and figures already in the output folder")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--recover", action="store_true",
                    help="rewrite a recording whose writer was killed (no summary) in place as a "
                         "valid, indexed MCAP with every complete chunk, marked incomplete")
    args = ap.parse_args(argv)
    for f in args.files:
        what = not_a_file(f)
        if what is not None:
            raise Refused(f"{f}: {what}: name the recordings (.mcap files) to score")
    preflight.require()
    for f in args.files:
        holder = folder_holder(f)
        if holder is not None:
            raise Refused(f"{f}: a run is still writing here (pid {holder} holds its output "
                          "folder): score it when that run has ended")
    foreign = []
    for f in args.files:
        with open(f, "rb") as fh:
            if fh.read(len(MAGIC)) != MAGIC:
                foreign.append(str(f))
    if foreign:
        raise Refused(f"not an MCAP file (it does not begin with the MCAP magic): "
                      f"{', '.join(foreign)}")
    cut = [f for f in args.files if not is_closed(f)]
    if cut and not args.recover:
        raise Refused(f"not closed (its writer was killed?): {', '.join(map(str, cut))}; "
                      f"--recover rewrites it with every complete chunk")
    out = args.out or args.files[0].parent / "rescored"
    if (out / "summary.json").exists() and not args.overwrite:
        raise Refused(f"{out / 'summary.json'} exists; --out DIR writes elsewhere, --overwrite "
                      f"replaces it")
    problem = folder_problem(out)
    if problem:                                   # before anything is recovered or written
        raise Refused(f"{out}: {problem}: --out DIR writes elsewhere")
    for f in cut:
        try:
            kept = recover(f, verify=True)      # a file from anywhere: check every chunk
        except ValueError as err:
            raise Refused(err) from None
        except OSError as err:
            if not disk_full(err):
                raise
            raise Refused(f"{disk_full_message(f, err)}: not recovered") from None
        print(f"recovered {f}: {kept.chunks} complete chunks, "
              f"{kept.counts.get('/joint_states', 0)} samples ({kept.reason})")
    bad = unscored(score_recordings(args.files, out, plots=not args.no_plots))
    if bad:
        raise Failed(f"not scored: {'; '.join(bad)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
