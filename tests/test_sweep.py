"""Sweeps: the same answers on the local process pool and on a Dask LocalCluster."""
from __future__ import annotations

import math

import pytest

from scenarios.analysis.tasks import (montecarlo_tasks, run_tasks, sensor_montecarlo_tasks, severity_tasks,
                             summarize_severity)


@pytest.fixture(scope="module")
def local_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def test_sweep_gives_the_same_answers_on_the_local_pool_and_on_dask(local_cluster):
    tasks = (severity_tasks([0.0, 0.8], ["pid", "ppc"], 0.4)
             + montecarlo_tasks(2, ["tanblf"], 0.4) + sensor_montecarlo_tasks(2, ["smpid"], 0.4))
    local = run_tasks(tasks, workers=2)
    dask = run_tasks(tasks, dask_address=local_cluster)
    assert local == dask                                   # exact equality, task by task
    assert [r["controller"] for r in local] == [t["controller"] for t in tasks]
    assert all(r["samples_run"] == 2000 for r in local)


def test_a_sensor_task_reads_through_its_condition_and_its_seed():
    """Each sensor condition changes what the law reads, so E moves off the exact state's;
    the noise seed changes E in the Monte Carlo, and a rerun does not."""
    from scenarios.analysis.tasks import SENSOR_CONDITIONS, sensor_tasks
    tasks = sensor_tasks(["smpid"], 0.3)
    assert [t["condition"] for t in tasks] == list(SENSOR_CONDITIONS)
    res = run_tasks(tasks, workers=2)
    exact = res[0]["rms_rad"]
    assert all(r["rms_rad"] != exact for r in res[1:]), [r["condition"] for r in res]
    mc = run_tasks(sensor_montecarlo_tasks(2, ["smpid"], 0.3) * 2, workers=2)
    assert mc[0]["rms_rad"] != mc[1]["rms_rad"] and mc[:2] == mc[2:]


def test_largest_surviving_severity_stops_at_the_first_failure():
    results = [{"controller": "pid", "b2": b, "ppb_satisfied": ok}
               for b, ok in [(0.0, True), (0.2, True), (0.4, False), (0.6, True)]]
    results += [{"controller": "ppc", "b2": 0.0, "ppb_satisfied": False}]
    assert summarize_severity(results) == {"pid": 0.2, "ppc": None}


def test_a_bad_severity_is_refused():
    with pytest.raises(ValueError, match=r"joint_2\.effectiveness\.b"):
        run_tasks(severity_tasks([1.0], ["pid"], 0.1), workers=1)


def test_a_search_task_runs_at_its_rate_with_its_gains():
    """The task's rate and gain overrides are what runs: from xi(0) = 0 the literal law
    diverges within a few hundredths of a second, the gain-limited one does not (1 s)."""
    from scenarios.analysis.tasks import SEARCH_VARIANTS, run_task, search_tasks
    tasks = [t for t in search_tasks([2000.0], [0.0]) if t["scenario"] == "unknown_direction"
             and t["gains"]["nussbaum"] == "xi2_cos"]
    assert [t["variant"] for t in tasks] == list(SEARCH_VARIANTS)
    literal, limited = (run_task({**t, "duration_s": 1.0, "rate_hz": 5000.0}) for t in tasks)
    assert literal["samples_run"] < 250 and literal["diverged_at_s"] < 0.05
    assert literal["nussbaum_sign_changes"] >= 1
    assert limited["samples_run"] == 5000 and limited["diverged_at_s"] is None
    assert 0.5 * math.pi < limited["xi_end"] < 1.5 * math.pi       # N < 0: the right sign


def test_richardson_extrapolation_recovers_a_first_and_a_second_order_limit():
    from scenarios.analysis.studies import extrapolate
    rates = [5e3, 1e4, 2e4, 4e4, 8e4]
    for p, c in ((1.0, 3.0), (2.0, -40.0)):
        values = [1.5e-4 + c * (1.0 / r) ** p for r in rates]
        lim, order = extrapolate(rates, values)
        assert lim == pytest.approx(1.5e-4, rel=1e-9) and order == pytest.approx(p, rel=1e-9)
    assert extrapolate(rates, [1.0, None, 1.0, 1.0, 1.0]) == (1.0, None)   # finest three only
    assert extrapolate(rates, [1.0, 1.0, 1.0, None, 1.0]) == (None, None)  # a diverged run
    assert extrapolate(rates, [1.0, 1.0, 1.0, 2.0, 1.0]) == (1.0, None)    # no geometric decay


def test_a_fast_run_kept_on_a_slow_grid_is_the_full_run_subsampled_bit_for_bit():
    """keep_every runs every sample and keeps every k-th, in blocks: the kept samples are the
    full run's, whatever the block boundaries."""
    from ppc_controller_node.laws import make_law
    from puma_sim_node import plant
    from scenarios.backends import inprocess
    zero = (0.0, 0.0, 0.0)
    full = inprocess.simulate(make_law("ppc"), plant.PlantConfig(), zero, zero, 20000.0, 0.6)
    old = inprocess._BLOCK
    inprocess._BLOCK = 1000                           # several blocks in 12 000 samples
    try:
        kept = inprocess.simulate(make_law("ppc"), plant.PlantConfig(), zero, zero, 20000.0,
                                  0.6, keep_every=4)
    finally:
        inprocess._BLOCK = old
    assert len(kept.t) == 3000 and kept.t.tobytes() == full.t[::4].tobytes()
    for f in ("q", "qd", "u", "u_a", "diag"):
        assert getattr(kept, f).tobytes() == getattr(full, f)[::4].tobytes(), f
    with pytest.raises(ValueError, match="keep_every"):
        inprocess.simulate(make_law("ppc"), plant.PlantConfig(), zero, zero, 5000.0, 0.1,
                           keep_every=0)


def test_every_envelope_cell_is_a_valid_scenario_fault_section_and_the_limits_bind():
    """Each cell's faults load as a scenario file's ``faults`` would, the harsher levels are
    harsher (larger bias, deeper loss, more joints), and the torque-limited run never
    applies more than the PUMA 560 limits (faults aside: no bias at zero effort)."""
    from graph_common import schema
    from scenarios.analysis.studies import LAYOUTS, LEVELS, ONSETS, envelope_faults
    from scenarios.config import FaultSection
    for lv in LEVELS:
        for on in ONSETS:
            for la in LAYOUTS:
                schema.from_dict(FaultSection, envelope_faults(lv, on, la), "faults")
    paper = envelope_faults("paper", "20/30 s", "paper (bias j1, loss j2)")
    assert paper == {"joint_1": {"bias": {"start_s": 20.0, "expression":
                                          "1*(30*sin(q1*q2) + 19*cos(qd1*q2))"}},
                     "joint_2": {"effectiveness": {"start_s": 30.0, "b": 0.15, "a": 10.0}}}
    worst = envelope_faults("4x", "2/3 s", "both on all")
    assert all("bias" in worst[j] and worst[j]["effectiveness"]["b"] == 0.8 for j in worst)
    res = run_tasks([{"scenario": "initial_out_of_bound", "controller": c, "duration_s": 0.2,
                      "torque_limited": lim} for c in ("pid", "ppc_shaped") for lim in (False, True)],
                    workers=2)
    from ppc_controller_node.base import PUMA560_TORQUE_LIMITS_NM
    assert max(a / b for a, b in zip(res[0]["max_abs_effort_Nm"], PUMA560_TORQUE_LIMITS_NM)) > 1
    assert res[0]["rms_rad"] != res[1]["rms_rad"]          # the limit changed the PID's run


def test_the_limit_study_refuses_rates_it_cannot_score_on_one_grid(capsys):
    from scenarios import sweep
    for bad in ("5000,7500", "5000,abc", "5000,-10000", "", "5000,inf"):
        try:
            code = sweep.main(["limit", "--rates", bad, "--out", "/tmp/unused"])
        except SystemExit as exit_:                 # refused by the parser
            code = exit_.code
        err = capsys.readouterr().err
        assert code == 2 and err.startswith("error: ") and "--rates" in err, (bad, err)
        assert err.count("\n") == 1, err


BAD_LAW = '''
from ppc_controller_node.plugin import PluginLaw

class Bad(PluginLaw):
    def update(self, t_s, dt_s, q, qd, ref):
        if t_s > 0.05:
            raise RuntimeError("boom")
        return (0.0, 0.0, 0.0), {}
'''


def test_a_sweep_with_a_run_that_failed_says_so_and_keeps_the_others(procs, tmp_path):
    """A run of a sweep that fails (here a plug-in law that raises) is recorded as failed
    with its one line; the other runs are scored and written; the sweep exits 1 naming it.
    --replot of a file that is not a sweep's results is refused in one line."""
    import json
    import subprocess
    import sys
    from pathlib import Path
    (tmp_path / "badlaw.py").write_text(BAD_LAW)
    sweep = [sys.executable, str(Path(__file__).resolve().parents[1] / "scenarios" / "sweep.py")]
    env = {**procs.env, "PYTHONPATH": f"{tmp_path}:{procs.env.get('PYTHONPATH', '')}"}
    out = tmp_path / "sw"
    p = procs.start(sweep + ["severity", "--controllers", "badlaw:Bad,pid", "--b2", "0,0.5",
                             "--duration", "6", "--workers", "2", "--out", str(out)], env=env)
    stdout, err = p.communicate(timeout=300)
    assert p.returncode == 1, stdout + err
    assert err.strip().splitlines()[-1] == (
        "error: 2 of 4 runs failed, the first (badlaw:Bad in fault): law badlaw:Bad raised "
        "RuntimeError at t = 0.0502 s: boom"), err
    doc = json.loads((out / "severity.json").read_text())
    assert doc["run_errors"] == 2 and len(doc["results"]) == 4
    assert [r["controller"] for r in doc["results"] if "run_error" in r] == ["badlaw:Bad"] * 2
    assert all(r["samples_run"] == 30000 and r["rms_rad"] is not None   # 6 s at 5 kHz
               for r in doc["results"] if r["controller"] == "pid")
    (out / "severity.json").write_text("[1, 2")                 # not a sweep's results
    res = subprocess.run(sweep + ["severity", "--replot", "--out", str(out)], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "severity.json" in res.stderr
