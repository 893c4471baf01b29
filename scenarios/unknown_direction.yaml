# Beyond the paper: scenario 1 with the sign of the control gain left to the PC's Nussbaum
# search (the paper's Remark 1), not supplied by xi(0).
name: unknown_direction
description: "Scenario 1 with the control direction unknown to the PC: xi(0) = 0, N(0) = 0."
duration_s: 60.0
control_rate_hz: 5000.0
trajectory: slow
controllers: [pid, smpid, logblf, tanblf, ppc, ppc_limited]
gains:
  ppc:
    xi0: 0.0                 # N(0) = 0: neither sign supplied
    nussbaum: xi2_cos        # wrong-sign lobe (0, pi/2) first if g > 0, then (pi/2, 3 pi/2)
  ppc_limited:               # the same, with the sampled gain limit (not in the paper)
    xi0: 0.0
    nussbaum: xi2_cos
    sampled_gain_limit: 0.3  # |N| Lambda2 h <= 0.3 kg m^2: G <= 0.26 with lambda_min(M) = 1.14
  # the other variants, where a run lists them (paper.py runs every one), start as ppc does
  ppc_deadzone: {xi0: 0.0, nussbaum: xi2_cos}
  ppc_shaped: {xi0: 0.0, nussbaum: xi2_cos}
seed: 0
notes: >
  The default PC starts at xi(0) = 3.5, inside the stabilising lobe of xi^2 sin xi, which
  supplies the sign of the control gain. Here xi(0) = 0 and the law must find the sign itself.
  The paper's law (ppc) searches through the wrong-sign lobe first, which raises e2 and with
  it Lambda2 = ... + 0.5 |alpha1_dot|^2; where G = |N| Lambda2 h / lambda_min(M) passes 2
  before the search is over, it diverges (at which rates and for which N it does: the
  report's claim literal_diverges_from_zero over sweep.py search's runs).
  ppc_limited scales u and xi_dot together so that G stays bounded (ppc.py, "Sampled
  Nussbaum gain"). Where the search succeeds over (rate, N, xi(0)): sweep.py search.
  The benchmarks are model based and know the sign; they run as in scenario 1.
