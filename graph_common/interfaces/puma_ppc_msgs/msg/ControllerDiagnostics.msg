# The controller's diagnostics of one sample: /ppc_controller/diagnostics (msgs_conventions.md).
# Equation numbers are the paper's. A value a law does not have is NaN; flags and counts are
# float64 like the rest, so that every field plots.

std_msgs/Header header           # stamp: the answered sample's t_k; frame_id empty
string law                       # the controller that computed it (ppc, pid, ..., module:Class)

float64 kappa_hat                # κ̂ of (16) (the PC's adaptive estimate)
float64 xi                       # ξ of (20) (the Nussbaum argument)
float64 n_xi                     # N(ξ) of (19)
float64 phi                      # Φ(t) of (9), the scaling function (1 at and after Ts)
float64 norm_z1                  # ‖z1‖ [rad] (BLF laws: ‖e1‖)
float64 norm_e1                  # ‖e1‖ [rad], e1 = q − x_d
float64 gamma1                   # the law's own bound γ1 [rad] (BLF laws: k_b)
float64 barrier_violation        # 1 if ‖z1‖²/γ1² reached the barrier's guard this sample, else 0
float64 barrier_violations       # how many samples did so since the start
float64 nussbaum_sign_changes    # sign changes of N(ξ) since the start (a warning sign)
float64 saturated                # 1 if the torque limit clipped u this sample, else 0

# The scenario's bound, which every law of the scenario is judged against:
# ‖e1(t)‖ < bound_gamma1 for t ≥ bound_settling_time_s.
float64 bound_gamma1             # [rad]
float64 bound_settling_time_s    # [s]

# The law's own diagnostics (its EXTRA: a plug-in law's, ctc's, the BLF laws'), under their
# names; empty for a law without.
string[] extra_names
float64[] extra_values
