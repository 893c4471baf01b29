"""The same-budget tuning: a seeded study is reproducible, starts from the hand-picked gains,
scores every case at the PUMA 560 torque limits, and its best gains are feasible (no case lost
or diverged) and no worse; every law draws its own multipliers."""
from __future__ import annotations

import json

import pytest

from scenarios import tune


@pytest.fixture
def short(monkeypatch):
    monkeypatch.setattr(tune, "DURATION_S", 0.4)


def test_a_seeded_study_is_reproducible_and_its_best_is_feasible_and_no_worse(short):
    a, b = tune.study("pid", 5, seed=3), tune.study("pid", 5, seed=3)
    assert a["history"] == b["history"] and a["best_gains"] == b["best_gains"]
    assert a["history"][0]["multipliers"] == {"kp": 1.0, "ki": 1.0, "kd": 1.0}
    assert a["hand_picked"] == a["history"][0]
    best = a["best"]
    assert best["ppb_satisfied"] and best["diverged_at_s"] is None
    assert best["objective"] <= a["hand_picked"]["objective"]
    assert set(best["cases"]) == set(tune.CASES)
    assert best["objective"] == pytest.approx(sum(sum(c["rms_rad"])
                                                  for c in best["cases"].values()))
    m = best["multipliers"]
    assert a["best_gains"]["kp"] == pytest.approx([800.0 * m["kp"], 1500.0 * m["kp"],
                                                   500.0 * m["kp"]])
    c = tune.study("pid", 5, seed=4)
    assert c["history"][1:] != a["history"][1:]                # the seed is what differs


def test_the_tuned_gains_are_what_the_tuned_sweep_runs(tmp_path, short):
    from scenarios.analysis.studies import tuned_tasks
    from scenarios.analysis.tasks import run_task
    doc = tune.study("ppc", 3, seed=0)
    path = tmp_path / "tuned.json"
    path.write_text(json.dumps({"trials": 3, "seed": 0, "gains": {"ppc": doc["best_gains"]}}))
    tasks = tuned_tasks(0.4, ["normal"], json.loads(path.read_text())["gains"], ["ppc", "pid"])
    assert [t["controller"] for t in tasks] == ["ppc", "ppc"]   # laws without gains left out
    limited = next(t for t in tasks if t.get("torque_limited"))
    r = run_task(limited)                     # the tuned case, at the limits as it was scored
    assert sum(r["rms_rad"]) == pytest.approx(sum(doc["best"]["cases"]["normal"]["rms_rad"]),
                                              rel=1e-12)


def test_bad_tuning_arguments_are_refused_in_one_line(capsys):
    assert tune.main(["--laws", "pid,lqr"]) == 2
    assert "lqr" in capsys.readouterr().err
    assert tune.main(["--trials", "0"]) == 2


def test_every_law_draws_its_own_multipliers(tmp_path, short):
    """Two laws of the same gains (LogBLF and TanBLF tune k1, k2) are seeded apart: --seed plus
    each law's place, so their studies do not draw the same multipliers."""
    assert tune.main(["--trials", "3", "--laws", "logblf,tanblf", "--seed", "5",
                      "--out", str(tmp_path), "--workers", "1"]) == 0
    a, b = (json.loads((tmp_path / f"{law}.json").read_text()) for law in ("logblf", "tanblf"))
    assert (a["seed"], b["seed"]) == (5 + list(tune.TUNED).index("logblf"),
                                      5 + list(tune.TUNED).index("tanblf"))
    assert [t["multipliers"] for t in a["history"][1:]] != [t["multipliers"]
                                                          for t in b["history"][1:]]
