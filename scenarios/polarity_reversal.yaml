# Beyond the paper: every actuator's polarity reversed at 30 s (a wiring fault), which flips
# the sign of the control gain g(q) = M(q)^-1 mid-run; eq. (3) cannot express it.
name: polarity_reversal
description: "Scenario 1 with every actuator reversed at 30 s; the PCs start with the sign supplied."
duration_s: 60.0
control_rate_hz: 5000.0
trajectory: slow
controllers: [pid, smpid, logblf, tanblf, ppc, ppc_limited]
gains:
  # every PC starts as in scenario 1 (xi(0) = 3.5 in the stabilising lobe of xi^2 sin xi), so
  # that it is alive at the reversal and the search starts there
  ppc_limited: {sampled_gain_limit: 0.3}
faults:
  joint_1: {reversal: {start_s: 30.0}}
  joint_2: {reversal: {start_s: 30.0}}
  joint_3: {reversal: {start_s: 30.0}}
seed: 0
notes: >
  A reversal of all three joints is the case the Nussbaum gain is for (one scalar sign);
  reversing only some joints makes g(q) indefinite, outside the paper's assumptions. The
  benchmarks take the sign from their model, which the reversal makes wrong. With the sampled
  gain limit (ppc_limited) xi can move on to the next lobe of the right sign. Whether the
  paper's law keeps the bound after the reversal, over rate, N and xi(0): the report's claim
  literal_never_after_reversal over sweep.py search's runs; the torque a search from xi(0) = 0
  takes: the claim search_beyond_the_arm.
