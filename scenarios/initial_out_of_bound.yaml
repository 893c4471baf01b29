# Scenario 4 of the paper (Section 4.4): initial condition Set2, outside the PPB.
name: initial_out_of_bound
description: "Scenario 4: initial condition Set2 = [0, -pi/3, -pi/10], |e1(0)| = 1.093 > gamma1."
duration_s: 60.0
control_rate_hz: 5000.0
initial:
  position: [0.0, -1.0471975511965976, -0.3141592653589793]
  velocity: [0.0, 0.0, 0.0]
trajectory: slow
controllers: [pid, smpid, logblf, tanblf, ppc, ppc_shaped]
seed: 0
notes: >
  Finding: with the paper's gains the paper's PC asks for ~1e5 N m at t = 0 from here
  (alpha1(0) = -200.8 e1(0), xi_dot(0) ~ 1.4e7 1/s) and diverges within milliseconds at any
  sampled rate tried; ppc runs so that the finding stays visible, ppc_shaped (the reference
  shaping variant, ppc_controller_node/ppc.py) beside it.
  The BLF benchmarks start outside their barrier and raise their barrier flag.
