# Beyond the paper: every actuator's polarity reversed at 30 s (a wiring fault), which flips
# the sign of the control gain g(q) = M(q)^-1 mid-run; eq. (3) cannot express it.
name: polarity_reversal
description: "Scenario 1 with every actuator reversed at 30 s; PCs as in unknown_direction."
duration_s: 60.0
control_rate_hz: 5000.0
trajectory: slow
controllers: [pid, smpid, logblf, tanblf, ppc, ppc_limited]
gains:
  ppc: {xi0: 0.0, nussbaum: xi2_cos}
  ppc_limited: {xi0: 0.0, nussbaum: xi2_cos, sampled_gain_limit: 0.3}
  # the other variants, where a run lists them (paper.py runs every one), start as ppc does
  ppc_deadzone: {xi0: 0.0, nussbaum: xi2_cos}
  ppc_shaped: {xi0: 0.0, nussbaum: xi2_cos}
faults:
  joint_1: {reversal: {start_s: 30.0}}
  joint_2: {reversal: {start_s: 30.0}}
  joint_3: {reversal: {start_s: 30.0}}
seed: 0
notes: >
  A reversal of all three joints is the case the Nussbaum gain is for (one scalar sign);
  reversing only some joints makes g(q) indefinite, outside the paper's assumptions. The
  benchmarks know the sign from their model and lose the arm at once; the paper's PC diverges
  within 3 ms of the reversal. With the sampled gain limit (ppc_limited) xi moves on to the next lobe of the
  right sign; the bound after Ts is kept or lost depending on rate and N (sweep.py search);
  the torque it takes is far above the PUMA 560 limits (see the report).
