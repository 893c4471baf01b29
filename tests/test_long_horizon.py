"""The PC over a long horizon: what ends the paper's law, and that ppc_deadzone does not end.

The sampled e2 loop is stable only while G = |N(xi)| Lambda2 h / lambda_min(M) < 2, and xi
drifts up as long as e2 is not 0 (xi_dot = Lambda2 |e2|^2). The paper's law (``ppc``)
therefore fails either when G crosses 2 or when xi leaves its lobe at 2 pi; ``ppc_deadzone``
holds xi while |e2| <= xi_dead_zone and keeps the bound (``ppc_controller_node/ppc.py``).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ppc_controller_node.laws import make_law
from puma_sim_node.model import mass_matrix
from scenarios.backends.inprocess import simulate
from scenarios.config import SCENARIO_DIR, load_scenario, resolve


def _run(scenario: str, rate_hz: float, duration_s: float, name: str):
    r = resolve(load_scenario(SCENARIO_DIR / f"{scenario}.yaml"), controllers=[name],
                output_dir="/tmp/unused", allow_large=True)
    law = make_law(name, r.gains[name], r.trajectory)
    res = simulate(law, r.plant, r.initial.q, r.initial.qd, rate_hz, duration_s, r.faults,
                   r.max_speed_rad_s)
    return law, res


def _lambda_min(law, t: np.ndarray) -> float:
    return min(np.linalg.eigvalsh(mass_matrix(np.array(law.trajectory(s)[0])))[0]
               for s in t[:: max(1, len(t) // 200)])


def test_at_2_khz_the_papers_law_diverges_where_the_sampled_loop_gain_crosses_2():
    law, res = _run("normal", 2000.0, 40.0, "ppc")
    assert res.diverged_at_s is not None and 20.0 < res.diverged_at_s < 40.0
    h, k2 = 1.0 / 2000.0, law.gains.k2
    lam = _lambda_min(law, res.t)
    # G with Lambda2 >= k2 (Lambda2 = k2 + 0.5 kappa_hat phi^2 + 0.5 |alpha1_dot|^2 ~ k2 here)
    G = np.abs(res.scalar("N_xi")) * k2 * h / lam
    before = res.t < res.diverged_at_s - 2.0
    assert G[before][-1] == pytest.approx(2.0, abs=0.1)     # the criterion at the blow-up
    assert G[res.t < 10.0].max() < 1.95                     # and well inside it earlier
    assert np.all(np.diff(res.scalar("xi")) >= 0.0)         # xi only drifts up
    # still in its lobe until the blow-up throws it out: the lobe's end is not the cause
    assert res.scalar("nussbaum_sign_changes")[before][-1] == 0


def test_at_5_khz_the_papers_law_leaves_its_lobe_and_diverges_in_scenario_2():
    _, res = _run("fault", 5000.0, 300.0, "ppc")
    assert res.diverged_at_s is not None and 60.0 < res.diverged_at_s < 300.0
    xi = res.scalar("xi")
    left = int(np.argmax(xi > 2.0 * math.pi))
    assert xi[left] > 2.0 * math.pi and res.t[left] < res.diverged_at_s     # N's sign flipped
    assert res.scalar("nussbaum_sign_changes")[-1] >= 1


@pytest.mark.parametrize("scenario, rate_hz", [("normal", 2000.0), ("fault", 5000.0),
                                               ("fault_severe", 5000.0)])
def test_the_dead_zone_keeps_the_bound_for_ten_minutes_with_xi_in_its_first_lobe(scenario,
                                                                                  rate_hz):
    law, res = _run(scenario, rate_hz, 600.0, "ppc_deadzone")
    assert res.diverged_at_s is None and len(res.t) == round(600.0 * rate_hz)
    after = res.t >= law.gains.settling_time_s
    assert res.scalar("norm_e1")[after].max() < 0.01 * law.gains.gamma1
    xi = res.scalar("xi")
    assert math.pi < xi.min() and xi.max() < 2.0 * math.pi              # N < 0 throughout
    assert res.scalar("nussbaum_sign_changes")[-1] == 0
    # xi is held for most of the run: it moves only while |e2| > xi_dead_zone
    assert np.mean(np.diff(xi) == 0.0) > 0.9
