"""Tune every law's gains with the same budget (beyond the paper, which gives no benchmark
gains): one seeded optuna study per law on the cases a user would tune for, in-process.

    python scenarios/tune.py [--trials 60] [--seed 0] [--laws pid,ppc,...] [--out report/tuning]
                             [--workers 2]

Each study searches a multiplier m in [1/100, 100] (log-uniform) on each of the law's
:data:`TUNED` gains (a per-joint gain is scaled on all joints alike), starting from the
hand-picked gains (m = 1, the first trial), with optuna's TPE sampler seeded by ``--seed``
plus the law's place in :data:`TUNED` (every law draws its own multipliers) and the trials run
one after the other, so a study is reproducible. Objective: the sum of the three E_i over the
:data:`CASES` (``tasks.TUNING_CASES``: scenario 1, scenario 2, scenario 1 under sensor noise;
60 s at 5 kHz, every actuator saturating at the PUMA 560 torque limits); constraint: every
case keeps its bound after Ts (a diverged run is infeasible). The gains the study does not tune (the bound's
Ts and gamma1, the barrier kb, a variant's own switch, xi(0), N) keep their values.

Writes OUT/<law>.json (budget, search space, every trial, the best feasible gains) and
OUT/tuned.json (law -> best gains as a scenario file's ``gains`` entry), which
``python scenarios/sweep.py tuned`` and ``envelope --tuned`` run.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from scenarios import command

command.start()                                 # before the imports that start numpy and numba
from graph_common import compiling
from scenarios import preflight
from scenarios.command import Parser, Refused, whole
from scenarios.analysis.tasks import TUNING_CASES, pool_map, run_task
from scenarios.config import folder_problem
from ppc_controller_node.laws import gain_defaults
from scenarios.analysis.scoring import torque_ratio

#: law -> the gains a study tunes (each by one multiplier)
TUNED: dict[str, tuple[str, ...]] = {
    "pid": ("kp", "ki", "kd"),
    "smpid": ("lambda1", "lambda2", "kd", "k_switch"),
    "logblf": ("k1", "k2"),
    "tanblf": ("k1", "k2"),
    "ppc": ("k1", "k2", "sigma"),
    "ppc_deadzone": ("k1", "k2", "sigma"),
    "ppc_limited": ("k1", "k2", "sigma"),
    "ppc_shaped": ("k1", "k2", "sigma"),
    "ctc": ("kp", "kd"),
}
#: the cases every study is scored on (name -> the task's overrides), each at the PUMA 560
#: torque limits, over DURATION_S
CASES = {name: case for name, (_, case) in TUNING_CASES.items()}
DURATION_S = 60.0
#: the multiplier's range
LOW, HIGH = 0.01, 100.0


def scaled(law: str, multipliers: dict[str, float]) -> dict[str, object]:
    """Law ``law``'s gains overrides: each tuned gain's default times its multiplier."""
    d = gain_defaults(law)
    out: dict[str, object] = {}
    for name, m in multipliers.items():
        v = d[name]
        out[name] = [float(m * x) for x in v] if isinstance(v, tuple) else float(m * v)
    return out


def evaluate(law: str, multipliers: dict[str, float]) -> dict:
    """One trial: every case of :data:`CASES` with the scaled gains; the objective (None: a
    case diverged), whether every case kept its bound, the largest commanded torque over the
    limits, per case its scores."""
    runs = {}
    for name, case in CASES.items():
        r = run_task({**case, "controller": law, "duration_s": DURATION_S,
                      "torque_limited": True, "gains": scaled(law, multipliers)})
        if "run_error" in r:              # not a trial's score: the study cannot go on
            raise command.Failed(f"{law} with gain multipliers {multipliers}: "
                                 f"{r['run_error']}")
        runs[name] = r
    diverged = next((r["diverged_at_s"] for r in runs.values()
                     if r["diverged_at_s"] is not None), None)
    return {"objective": None if diverged is not None else
            float(sum(sum(r["rms_rad"]) for r in runs.values())),
            "torque_ratio": None if diverged is not None else
            max(torque_ratio(r) for r in runs.values()),
            "ppb_satisfied": not any(r["ppb_satisfied"] is False for r in runs.values()),
            "diverged_at_s": diverged,
            "cases": {name: {"rms_rad": r["rms_rad"], "ppb_satisfied": r["ppb_satisfied"],
                             "diverged_at_s": r["diverged_at_s"]} for name, r in runs.items()}}


def violation(res: dict) -> float:
    """The trial's constraint, feasible at <= 0: the number of cases that lost their bound
    after Ts (a case shorter than Ts has none to lose), 1e3 for a trial where one diverged."""
    if res["objective"] is None:
        return 1e3
    return float(sum(c["ppb_satisfied"] is False for c in res["cases"].values()))


def study(law: str, trials: int, seed: int) -> dict:
    """The seeded study of ``law``: every trial, and the best feasible one."""
    # optuna loads only for a study
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    names = TUNED[law]
    results: dict[int, dict] = {}

    def objective(trial):
        m = {n: trial.suggest_float(n, LOW, HIGH, log=True) for n in names}
        res = evaluate(law, m)
        results[trial.number] = {"multipliers": m, **res}
        trial.set_constraint("bound", violation(res))
        return res["objective"] if res["objective"] is not None else 1e3

    sampler = optuna.samplers.TPESampler(seed=seed)
    s = optuna.create_study(direction="minimize", sampler=sampler)
    s.enqueue_trial({n: 1.0 for n in names})          # the hand-picked gains first
    t0 = time.monotonic()
    s.optimize(objective, n_trials=trials, n_jobs=1)
    feasible = [k for k, v in results.items() if violation(v) <= 0.0]
    best = min(feasible, key=lambda k: results[k]["objective"]) if feasible else None
    return {"law": law, "cases": list(CASES), "duration_s": DURATION_S, "trials": trials,
            "seed": seed, "sampler": "TPESampler", "optuna": optuna.__version__,
            "search_space": {n: [LOW, HIGH, "log-uniform multiplier"] for n in names},
            "wall_s": round(time.monotonic() - t0, 1),
            "hand_picked": results[0], "best_trial": best,
            "best": None if best is None else results[best],
            "best_gains": None if best is None else scaled(law, results[best]["multipliers"]),
            "history": [results[k] for k in sorted(results)]}


@command.boundary
def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="tune.py", description=command.summary(__doc__))
    ap.add_argument("--trials", type=whole(1, 100_000, "a whole number"), default=60)
    ap.add_argument("--seed", type=whole(0, 2 ** 32 - 1, "a seed"), default=0)
    ap.add_argument("--laws", default=",".join(TUNED))
    ap.add_argument("--out", type=Path, default=Path("report/tuning"))
    ap.add_argument("--workers", type=whole(1, 1024, "a whole number"), default=2)
    args = ap.parse_args(argv)
    laws = [x for x in args.laws.split(",") if x]
    bad = [x for x in laws if x not in TUNED]
    if bad or not laws:
        raise Refused(f"--laws: not tunable: {bad or args.laws!r} (choose from "
                      f"{', '.join(TUNED)})")
    preflight.require()
    problem = folder_problem(args.out)
    if problem:                                   # before the trials, not after them
        raise Refused(f"--out {args.out}: {problem}")
    compiling.prepare_cache()
    args.out.mkdir(parents=True, exist_ok=True)
    docs = pool_map(study, laws, [args.trials] * len(laws),
                    [args.seed + list(TUNED).index(law) for law in laws], workers=args.workers)
    tuned = {}
    for doc in docs:
        (args.out / f"{doc['law']}.json").write_text(json.dumps(doc, indent=2))
        tuned[doc["law"]] = doc["best_gains"]
        hp, b = doc["hand_picked"], doc["best"]
        print(f"{doc['law']:13s} hand-picked sum E {hp['objective']!s:>24s}  best "
              f"{(b or {}).get('objective')!s:>24s}  ({doc['wall_s']} s)")
    (args.out / "tuned.json").write_text(json.dumps(
        {"trials": args.trials, "seed": args.seed, "gains": tuned}, indent=2))
    print(f"results: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
