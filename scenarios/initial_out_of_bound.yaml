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
  With the paper's gains the paper's PC starts from here with alpha1(0) = -Lambda1(0) e1(0)
  and a large xi_dot(0); what it does then, at 5 kHz and over rates: the report's claim
  ppc_settles_from_set2 (its numbers: Lambda1(0), xi_dot(0), max |u|) and the continuous-time
  limit's rows. ppc runs so that this stays visible, ppc_shaped (the reference shaping
  variant, ppc_controller_node/ppc.py) beside it. The BLF benchmarks start outside their
  barrier and raise their barrier flag.
