# Scenario 2 with an 80 % effectiveness loss on joint 2 (paper, Section 4.2, Figs. 11-12).
name: fault_severe
description: "Scenario 2 with b2 = 0.8: 80 % effectiveness loss on joint 2 at 30 s."
duration_s: 60.0
control_rate_hz: 5000.0
trajectory: slow
controllers: [pid, smpid, logblf, tanblf, ppc]
faults:
  joint_1:
    bias: {start_s: 20.0, expression: "30*sin(q1*q2) + 4*cos(qd1*q2) + 15*cos(qd1*q2)"}
  joint_2:
    effectiveness: {start_s: 30.0, b: 0.8, a: 10.0}
seed: 0
notes: >
  The paper shows only the PC for this case; all five are run here so that its claim that
  only the PC keeps the bound with b2 = 0.8 can be checked (the report's claim
  only_the_pc_keeps_the_bound_at_b2_0.8).
