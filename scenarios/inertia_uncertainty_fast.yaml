# Beyond the paper: scenario 5 where the draw can show something. The paper's scenario 5 runs
# the slow trajectory (xdd_d ~ 4e-3 rad/s^2) and perturbs the inertia matrix only, so M(q) qdd
# is tiny and gravity stays nominal: no law's E moves in its first four digits. Here the
# appendix's fast trajectory, three times the published tolerances, and the gravity constants
# drawn too.
name: inertia_uncertainty_fast
description: "Scenario 5 on the fast trajectory, 3x the tolerances, gravity constants drawn too."
duration_s: 60.0
control_rate_hz: 5000.0
trajectory: fast
controllers: [pid, smpid, logblf, tanblf, ppc]
inertia_uncertainty:
  time_s: 10.0
  scale: 3.0
  seed: 1
  gravity: true
seed: 0
notes: >
  The model-based benchmarks (SMPID, LogBLF, TanBLF, CTC) keep the nominal constants, so from
  10 s on their model is wrong in M(q) and in G(q); the PC and PID use no model.
