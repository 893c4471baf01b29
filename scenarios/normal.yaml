# Scenario 1 of the paper (Section 4.1): fault-free tracking from Set1 = [0, 0, 0].
name: normal
description: "Scenario 1: normal condition, initial condition Set1, slow trajectory."
duration_s: 60.0
control_rate_hz: 5000.0
initial:
  position: [0.0, 0.0, 0.0]
  velocity: [0.0, 0.0, 0.0]
trajectory: slow
controllers: [pid, smpid, logblf, tanblf, ppc]
seed: 0
notes: >
  The paper gives no horizon, control rate, Nussbaum function, xi(0) or kappa_hat(0).
  Horizon 60 s: long enough for the faults of scenario 2 (20 s and 30 s). 5 kHz: the sampled
  e2 loop of the PC is stable only while |N(xi)| Lambda2 h / lambda_min(M) < 2 with the
  paper's k2 = 300 (the PC at 1 kHz: the report's claim h3_rate_explains_the_gap and its
  experiment). PC defaults: N = xi^2 sin(xi), xi(0) = 3.5, kappa_hat(0) = 0.1 (see
  ppc_controller_node/ppc.py).
  Friction and disturbance as printed, including the joint-3 term -1.8 qd3 (negative damping).
  x_d,3 = sin(t/(5 pi) + pi/2) - 1 is identical to x_d,1, as printed.
