"""The PC of the paper, eqs. (7)-(20), transcribed symbol for symbol with numpy.

A reading aid and an independent check of ``ppc_controller_node/ppc.py``: no shared code with
the kernel beyond the trajectory (x_d and its derivatives), written for clarity (vectors as
numpy arrays, one line per equation), not speed. The sampled rules of the kernel (held rates of
xi and kappa_hat between samples, the barrier saturation) are outside what this checks: it
takes xi and kappa_hat as given and evaluates one instant.
"""
from __future__ import annotations

import math

import numpy as np

NUSSBAUM = {"xi2_cos": lambda xi: xi ** 2 * math.cos(xi),
            "xi2_sin": lambda xi: xi ** 2 * math.sin(xi),
            "exp_cos": lambda xi: math.exp(xi ** 2 / 2.0) * math.cos(math.pi * xi / 2.0)}


def scaling(t: float, Ts: float, m: float) -> tuple[float, float, float]:
    """(9): Phi = 1 - ((Ts - t)/Ts)^m for t < Ts, else 1; with dPhi/dt and d2Phi/dt2."""
    if t >= Ts:
        return 1.0, 0.0, 0.0
    r = (Ts - t) / Ts
    return 1.0 - r ** m, m / Ts * r ** (m - 1), -m * (m - 1) / Ts ** 2 * r ** (m - 2)


def lambda1(g, t: float, e1: np.ndarray) -> float:
    """(13): Lambda1 = k1 + (Phi^2 / 2 + Phi_dot^2 |e1|^2) sec^2(pi z1^T z1 / (2 gamma1^2))."""
    Phi, Phid, _ = scaling(t, g.settling_time_s, g.n_bar + g.nu)
    z1 = Phi * e1                                                       # (12)
    chi1 = math.pi * (z1 @ z1) / (2.0 * g.gamma1 ** 2)
    return g.k1 + (0.5 * Phi ** 2 + Phid ** 2 * (e1 @ e1)) / math.cos(chi1) ** 2


def pc(g, trajectory, t: float, q: np.ndarray, qd: np.ndarray, xi: float,
       kappa_hat: float) -> dict[str, object]:
    """Every symbol of the PC at time t for the state (q, qd) and the adaptive states
    (xi, kappa_hat); Lambda3 and alpha1_dot from their closed forms (17)."""
    x_d, xd_d, xdd_d = (np.asarray(v, dtype=float) for v in trajectory(t))
    Phi, Phid, Phidd = scaling(t, g.settling_time_s, g.n_bar + g.nu)    # (9)
    e1 = q - x_d                                                        # (10)
    e1d = qd - xd_d
    z1 = Phi * e1                                                       # (12)
    z1d = Phid * e1 + Phi * e1d
    chi1 = math.pi * (z1 @ z1) / (2.0 * g.gamma1 ** 2)
    sec2 = 1.0 / math.cos(chi1) ** 2
    W = 0.5 * Phi ** 2 + Phid ** 2 * (e1 @ e1)
    L1 = g.k1 + W * sec2                                                # (13)
    alpha1 = xd_d - L1 * e1                                             # (13)
    Wd = Phi * Phid + 2.0 * Phid * Phidd * (e1 @ e1) + 2.0 * Phid ** 2 * (e1 @ e1d)
    chi1d = math.pi * (z1 @ z1d) / g.gamma1 ** 2
    L3 = Wd * sec2 + W * 2.0 * sec2 * math.tan(chi1) * chi1d            # (17) = dLambda1/dt
    alpha1d = xdd_d - L1 * e1d - L3 * e1                                # (17)
    e2 = qd - alpha1                                                    # (11)
    phi0 = (qd @ qd) + np.linalg.norm(qd) + 1.0                         # (7)
    phi = phi0 + 1.0                                                    # (8)
    L2 = 0.5 * kappa_hat * phi ** 2 + 0.5 * (alpha1d @ alpha1d) + g.k2  # (15)
    alpha2 = L2 * e2                                                    # (15)
    N = NUSSBAUM[g.nussbaum](xi)                                        # (19)
    u = N * alpha2                                                      # (14)
    xi_dot = e2 @ alpha2                                                # (20)
    kappa_in = 0.5 * (e2 @ e2) * phi ** 2                               # (16), its input
    kappa_hat_dot = kappa_in - g.sigma * kappa_hat                      # (16)
    return dict(Phi=Phi, e1=e1, z1=z1, Lambda1=L1, alpha1=alpha1, Lambda3=L3, alpha1d=alpha1d,
                e2=e2, phi=phi, Lambda2=L2, alpha2=alpha2, N=N, u=u, xi_dot=xi_dot,
                kappa_in=kappa_in, kappa_hat_dot=kappa_hat_dot, rho=(z1 @ z1) / g.gamma1 ** 2)


def variants(g, r: dict[str, object], dt: float) -> tuple[np.ndarray, float]:
    """(u, xi_dot) of the named variants ``ppc_limited`` and ``ppc_deadzone`` on top of (14)
    and (20) (``ppc.py``), for the gains ``g`` (the paper's law's have neither field), the
    symbols ``r`` of :func:`pc` and the sample step dt: both scaled by s = L / (|N| Lambda2 dt)
    where that is < 1 (L = sampled_gain_limit), and xi_dot = 0 while |e2| <= xi_dead_zone."""
    s = 1.0
    limit, dead_zone = getattr(g, "sampled_gain_limit", 0.0), getattr(g, "xi_dead_zone", 0.0)
    if limit > 0.0:
        G = abs(r["N"]) * r["Lambda2"] * dt
        if G > limit:
            s = limit / G
    xi_dot = s * r["xi_dot"]
    if dead_zone > 0.0 and np.linalg.norm(r["e2"]) <= dead_zone:
        xi_dot = 0.0
    return s * r["N"] * r["alpha2"], xi_dot
