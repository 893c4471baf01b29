r"""The proposed prescribed-performance controller (PC), paper eqs. (9)-(20).

Tangent barrier Lyapunov function on the scaled error, a scaling function with user-set settling
time, a Nussbaum gain for the unknown control gain g(q) = M(q)^-1, and one adaptive law.

===============  ==========================================================  ======  ========
symbol           meaning                                                     shape   unit
===============  ==========================================================  ======  ========
Phi              scaling function (9), Phi(0) = 0, Phi(t >= Ts) = 1           scalar  -
e1 = q - x_d     tracking error (10)                                         (3,)    rad
z1 = Phi e1      scaled tracking error (12)                                  (3,)    rad
chi1             0.5 pi z1^T z1 / gamma1^2                                   scalar  rad
Lambda1          k1 + (0.5 Phi^2 + Phid^2 |e1|^2) sec^2 chi1  (13)            scalar  1/s
alpha1           virtual control xd_d - Lambda1 e1  (13)                     (3,)    rad/s
Lambda3          d Lambda1 / dt  (17)                                        scalar  1/s^2
alpha1_dot       xdd_d - Lambda1 e1_dot - Lambda3 e1  (17)                   (3,)    rad/s^2
e2 = qd - alpha1 velocity error (11)                                         (3,)    rad/s
phi              core function phi0 + 1, phi0 = |qd|^2 + |qd| + 1  (7, 8)    scalar  -
Lambda2          0.5 kappa_hat phi^2 + 0.5 |alpha1_dot|^2 + k2  (15)         scalar  -
alpha2           Lambda2 e2  (15)                                            (3,)    -
N(xi)            Nussbaum gain (19)                                          scalar  -
u                N(xi) alpha2, commanded torque (14)                         (3,)    N m
xi_dot           e2^T alpha2  (20)                                           scalar  1/s
kappa_hat_dot    0.5 e2^T e2 phi^2 - sigma kappa_hat  (16)                   scalar  1/s
===============  ==========================================================  ======  ========

Units: the paper's law is dimensionally loose (u in N m = N x Lambda2 x e2 with e2 in rad/s);
the gains carry whatever units make u come out in N m. The law never reads M(q).

Sampled implementation (documented rule). The law is evaluated once per sample t_k from the
measured (q, qd). The adaptive states are held rates between samples: at the start of a call
with time t_k they are advanced from t_{k-1} with the rates computed at t_{k-1}:

* xi_k = xi_{k-1} + (t_k - t_{k-1}) xi_dot_{k-1}                  (forward Euler of (20)),
* kappa_hat_k = e^{-sigma dt} kappa_hat_{k-1} + (1 - e^{-sigma dt}) r_{k-1} / sigma with
  r = 0.5 e2^T e2 phi^2 held: the exact solution of (16) for a held input, which keeps
  kappa_hat > 0 for every step size (the paper's positivity argument, sampled).

Barrier. The tan barrier is undefined once |z1| >= gamma1. The law never returns NaN: when
rho = z1^T z1 / gamma1^2 reaches ``barrier_rho_max`` (default 0.99), rho is saturated there
(chi1 = 0.495 pi, sec^2 chi1 ~ 4.1e3), which keeps every term finite and keeps the gain high;
the sample is flagged (``barrier_violation``) and counted (``barrier_violations``). With rho
saturated, Lambda1 is locally constant, so the tan term of Lambda3 is dropped (consistent with
the saturated Lambda1).

Defaults are the paper's (k1 = 200, k2 = 300, gamma1 = 0.1 rad, sigma = 1, Ts = 5 s, nu = 2,
n_bar = 2). The paper names neither N nor xi(0) nor kappa_hat(0).
Default N(xi) = xi^2 sin(xi) with xi(0) = 3.5: N(3.5) = -4.30, inside a stabilising (negative)
lobe (pi, 2 pi) that reaches -22 at xi ~ 4.8: this supplies the sign of the control gain.
kappa_hat(0) = 0.1 (any positive value; it decays at rate sigma).

Sampled Nussbaum gain. Between two samples the e2 loop is M e2_dot ~ N Lambda2 e2 with
N Lambda2 held, which is stable only while G = |N(xi)| Lambda2 h / lambda_min(M) < 2; and
xi_dot = Lambda2 |e2|^2 >= 0, so xi drifts while e2 is away from 0 (what that does to the
sampled law: ``docs/findings.md`` and ``report/report.md``).

``Ppc`` (law ``ppc``) is eqs. (9)-(20) as printed: no dead zone, no gain limit, no reference
shaping. Each modification is a law of its own name, sharing this kernel with the modification
switched on (:class:`PpcConstants`), so that a table row never calls a modified law "PC":

* ``ppc_deadzone`` (:class:`PpcDeadZone`): xi is held while |e2| <= ``xi_dead_zone`` =
  epsilon [rad/s] (default 0.05). Why: xi_dot >= 0 makes xi drift out of its lobe (pi, 2 pi)
  on long runs. Since e1_dot = -Lambda1 e1 + e2 with Lambda1 >= k1 (from (11), (13)), holding
  xi costs at most |e1| -> epsilon / k1 = 2.5e-4 rad = gamma1 / 400. What it changes: where
  |e2| stays below epsilon, N(xi) is a constant and the law a fixed-gain one.
* ``ppc_limited`` (:class:`PpcLimited`): where |N| Lambda2 dt > ``sampled_gain_limit`` = L
  [kg m^2] (default 0.3), both u = N alpha2 and xi_dot = e2^T alpha2 are scaled by
  s = L / (|N| Lambda2 dt) < 1. Why: the Nussbaum search (unknown direction, reversal) raises
  |N| Lambda2 until the sampled loop is unstable. Scaling both by the same s keeps the term
  (g N(xi) + 1) xi_dot of the paper's dV/dt in form, and bounds G <= L / lambda_min(M); it
  needs a lower bound on lambda_min(M), not the sign of the gain.
* ``ppc_shaped`` (:class:`PpcShaped`): the reference shaping below. Why: from an initial error
  far outside the bound (Set2) the literal law demands alpha1(0) = -Lambda1 e1(0).
* ``ppc_no_feedforward`` (:class:`PpcNoFeedforward`, an experiment of the report, not a law to
  use): x_d without its derivatives (xd_d = xdd_d = 0 in (10)-(17)), as a law that cannot
  differentiate the reference would see it.

Reference shaping (``ppc_shaped``; not in the paper). From Set2 the literal law demands
alpha1(0) = -Lambda1 e1(0) with Lambda1 >= k1 = 200 and diverges at any sampled rate. The
shaped law tracks x_s(t) = x_d(t) + beta(t) (q(0) - x_d(0)) instead, with the minimum-jerk
blend beta of :func:`minimum_jerk_blend` (1 at t = 0, 0 from Ts on, zero first and second
derivatives at both ends): x_s(0) = q(0) and xd_s(0) = xd_d(0), so e1 and e2 start at 0 (Phi
itself has Phi_dot(0) = m/Ts != 0 and was tried first: the velocity jump alone still drives xi
out of its lobe within a sample); x_s is C^2 with analytic derivatives; and x_s = x_d for
t >= Ts, so the prescribed bound |e1| < gamma1 after Ts is on the true error. Eqs. (9)-(20)
are unchanged.

References
----------
Prescribed performance control of a robotic manipulator with unknown control gain and assigned
settling time (the seed paper, ``shared/seed``), Section 3, eqs. (7)-(20), Lemma 1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ppc_controller_node.base import (KernelLaw, Vec3, diag_tuple, dot, floats3, jit,
                                      limits_or_inf, require_positive, saturate, scale, sub)
from ppc_controller_node.trajectory import SLOW, Trajectory

__all__ = ["PpcGains", "PpcDeadZoneGains", "PpcLimitedGains", "Ppc", "PpcDeadZone",
           "PpcLimited", "PpcShaped", "PpcNoFeedforward", "NUSSBAUM", "scaling_function",
           "minimum_jerk_blend", "ppc_kernel", "PpcMemory", "VirtualControl"]


@jit
def _n_xi2_cos(xi: float) -> float:
    return xi * xi * math.cos(xi)


@jit
def _n_xi2_sin(xi: float) -> float:
    return xi * xi * math.sin(xi)


@jit
def _n_exp_cos(xi: float) -> float:
    return math.exp(0.5 * xi * xi) * math.cos(0.5 * math.pi * xi)


#: Selectable Nussbaum functions N(xi) (Definition 3).
NUSSBAUM = {"xi2_cos": _n_xi2_cos, "xi2_sin": _n_xi2_sin, "exp_cos": _n_exp_cos}
NUSSBAUM_CODE = {name: i for i, name in enumerate(NUSSBAUM)}


@jit
def nussbaum(code: int, xi: float) -> float:
    """N(xi) of the function with index ``code`` in :data:`NUSSBAUM`."""
    if code == 0:
        return _n_xi2_cos(xi)
    if code == 1:
        return _n_xi2_sin(xi)
    return _n_exp_cos(xi)


@dataclass(frozen=True)
class PpcGains:
    """Parameters of the PC; defaults are the paper's where it gives them (Section 4)."""

    k1: float = 200.0            # (13) [1/s]
    k2: float = 300.0            # (15)
    gamma1: float = 0.1          # prescribed bound on |z1|, |e1| after Ts [rad]
    sigma: float = 1.0           # (16) leakage [1/s]
    settling_time_s: float = 5.0  # Ts of (9) [s]
    nu: float = 2.0              # (9), >= 2
    n_bar: float = 2.0           # (9), system order
    kappa_hat0: float = 0.1      # kappa_hat(0) > 0 (not given in the paper)
    xi0: float = 3.5             # xi(0) (not given in the paper)
    nussbaum: str = "xi2_sin"    # key of NUSSBAUM (not given in the paper)
    barrier_rho_max: float = 0.99  # saturation of z1^T z1 / gamma1^2, in (0, 1)
    torque_limits: Vec3 | None = None  # |u_i| <= torque_limits_i [N m]; None = off (the paper)

    def __post_init__(self) -> None:
        require_positive(self, "k1", "k2", "gamma1", "sigma", "settling_time_s", "n_bar",
                         "kappa_hat0", "torque_limits")
        if not self.nu >= 2.0:
            raise ValueError(f"PpcGains.nu must be >= 2, got {self.nu!r}")
        if self.nussbaum not in NUSSBAUM:
            raise ValueError(f"PpcGains.nussbaum must be one of {sorted(NUSSBAUM)}, "
                             f"got {self.nussbaum!r}")
        if not 0.0 < self.barrier_rho_max < 1.0:
            raise ValueError(f"PpcGains.barrier_rho_max must be in (0, 1), got "
                             f"{self.barrier_rho_max!r}")
        if not math.isfinite(self.xi0):
            raise ValueError(f"PpcGains.xi0 must be finite, got {self.xi0!r}")


@dataclass(frozen=True)
class PpcDeadZoneGains(PpcGains):
    """The gains of ``ppc_deadzone``: the paper's, and the dead zone of xi."""

    xi_dead_zone: float = 0.05   # |e2| at or below which xi is held [rad/s], > 0

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "xi_dead_zone")


@dataclass(frozen=True)
class PpcLimitedGains(PpcGains):
    """The gains of ``ppc_limited``: the paper's, and the sampled gain limit."""

    sampled_gain_limit: float = 0.3  # bound L on |N| Lambda2 h [kg m^2], > 0

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "sampled_gain_limit")


@jit
def scaling_function(t_s: float, settling_time_s: float, order: float) -> tuple[float, float, float]:
    r"""Scaling function (9) and its first two derivatives (Lemma 1 iii).

    .. math:: \Phi = 1 - \left(\frac{T_s - t}{T_s}\right)^{m},\quad
              \dot\Phi = \frac{m}{T_s}\left(1 - \frac{t}{T_s}\right)^{m-1},\quad
              \ddot\Phi = -\frac{m(m-1)}{T_s^2}\left(1 - \frac{t}{T_s}\right)^{m-2}

    for 0 <= t < Ts, and (1, 0, 0) afterwards.

    Parameters
    ----------
    t_s : time [s], >= 0.
    settling_time_s : Ts [s], > 0.
    order : m = n_bar + nu (>= 4 for the paper's n_bar = 2, nu >= 2).

    Returns
    -------
    (Phi [-], Phi_dot [1/s], Phi_ddot [1/s^2]).
    """
    if t_s >= settling_time_s:
        return 1.0, 0.0, 0.0
    r = 1.0 - t_s / settling_time_s
    m = order
    return (1.0 - r ** m, m / settling_time_s * r ** (m - 1.0),
            -m * (m - 1.0) / (settling_time_s * settling_time_s) * r ** (m - 2.0))


@jit
def minimum_jerk_blend(t_s: float, settling_time_s: float) -> tuple[float, float, float]:
    r"""beta(t) = 1 - (10 s^3 - 15 s^4 + 6 s^5), s = t / Ts, and its first two derivatives.

    beta(0) = 1, beta(Ts) = 0, and beta_dot, beta_ddot vanish at both ends; 0 for t >= Ts.

    Parameters
    ----------
    t_s : time [s], >= 0.
    settling_time_s : Ts [s], > 0.

    Returns
    -------
    (beta [-], beta_dot [1/s], beta_ddot [1/s^2]).
    """
    if t_s >= settling_time_s:
        return 0.0, 0.0, 0.0
    T = settling_time_s
    x = t_s / T
    return (1.0 - math.pow(x, 3.0) * (10.0 - 15.0 * x + 6.0 * x * x),
            -30.0 * x * x * ((1.0 - x) * (1.0 - x)) / T,
            -60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (T * T))


class PpcConstants(NamedTuple):
    """Kernel constants: the gains (``order`` = n_bar + nu, ``nussbaum`` as its index in
    :data:`NUSSBAUM`, torque limits inf = off), then the switches of the named variants (all
    off, 0 / False / True, in the paper's law ``ppc``)."""

    k1: float
    k2: float
    gamma1: float
    sigma: float
    settling_time_s: float
    order: float
    nussbaum: int
    barrier_rho_max: float
    limits: Vec3
    shape_reference: bool
    sampled_gain_limit: float
    xi_dead_zone: float
    feedforward: bool


class PpcExtra(NamedTuple):
    """The law's own diagnostics (the module's table): Lambda1 (13), Lambda2 (15), ‖e2‖
    [rad/s] and xi_dot (20)."""

    Lambda1: float
    Lambda2: float
    norm_e2: float
    xi_dot: float


class PpcMemory(NamedTuple):
    """What the PC keeps from one sample to the next (the kernel's ``mem``)."""

    xi: float                 # Nussbaum argument (20)
    kappa_hat: float          # adaptive estimate (16)
    started: bool             # a sample has been taken (the offset below is set)
    xi_dot: float             # rate of xi at the previous sample, held (20)
    kappa_in: float           # 0.5 e2^T e2 phi^2 at the previous sample, held (16)
    violations: float         # barrier violations so far
    sign_changes: float       # sign changes of N(xi) so far
    sign: float               # sign of N(xi) at the previous sample
    offset: Vec3              # q(0) - x_d(0) [rad] (the shaped reference's offset)


class VirtualControl(NamedTuple):
    """What eqs. (9)-(13), (17) give (:func:`virtual_control`)."""

    e1: Vec3                  # q - x_s (10) [rad]
    z1: Vec3                  # Phi e1 (12) [rad]
    Phi: float                # (9) [-]
    rho: float                # z1^T z1 / gamma1^2 [-]
    violation: bool           # rho >= barrier_rho_max (saturated there)
    Lambda1: float            # (13) [1/s]
    Lambda3: float            # d Lambda1 / dt (17) [1/s^2]
    alpha1: Vec3              # (13) [rad/s]
    alpha1_dot: Vec3          # (17) [rad/s^2]


@jit
def reference(k: PpcConstants, offset: Vec3, t_s: float, ref) -> tuple[Vec3, Vec3, Vec3]:
    """The reference the law tracks: x_d, or the shaped x_d + beta(t) offset.

    Parameters
    ----------
    k : the law's constants.
    offset : (3,) q(0) - x_d(0) [rad] (used only with ``k.shape_reference``).
    t_s : time [s].
    ref : the reference sample (x_d, xd_d, xdd_d) at t_s, each (3,).

    Returns
    -------
    (x_s, xd_s, xdd_s), each (3,) [rad, rad/s, rad/s^2].
    """
    x_d, xd_d, xdd_d = ref
    if not k.feedforward:          # the report's experiment: x_d without its derivatives
        xd_d, xdd_d = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    if not k.shape_reference:
        return x_d, xd_d, xdd_d
    b, bd, bdd = minimum_jerk_blend(t_s, k.settling_time_s)
    o = offset
    return ((x_d[0] + b * o[0], x_d[1] + b * o[1], x_d[2] + b * o[2]),
            (xd_d[0] + bd * o[0], xd_d[1] + bd * o[1], xd_d[2] + bd * o[2]),
            (xdd_d[0] + bdd * o[0], xdd_d[1] + bdd * o[1], xdd_d[2] + bdd * o[2]))


@jit
def virtual_control(k: PpcConstants, offset: Vec3, t_s: float, q: Vec3, qd: Vec3,
                    ref) -> VirtualControl:
    """Eqs. (9)-(13), (17): everything up to alpha1 and its analytic derivative.

    Parameters
    ----------
    k : the law's constants.
    offset : (3,) q(0) - x_d(0) [rad], see :func:`reference`.
    t_s : time [s].
    q : (3,) measured positions [rad].
    qd : (3,) measured velocities [rad/s].
    ref : the reference sample (x_d, xd_d, xdd_d) at t_s, each (3,).

    Returns
    -------
    :class:`VirtualControl`.
    """
    x_d, xd_d, xdd_d = reference(k, offset, t_s, ref)
    Phi, Phid, Phidd = scaling_function(t_s, k.settling_time_s, k.order)
    e1 = sub(q, x_d)
    e1d = sub(qd, xd_d)
    z1 = scale(Phi, e1)
    z1d = (Phid * e1[0] + Phi * e1d[0], Phid * e1[1] + Phi * e1d[1], Phid * e1[2] + Phi * e1d[2])
    ee = dot(e1, e1)
    g2 = k.gamma1 * k.gamma1
    rho = dot(z1, z1) / g2
    violation = rho >= k.barrier_rho_max
    chi1 = 0.5 * math.pi * min(rho, k.barrier_rho_max)
    c = math.cos(chi1)
    sec2 = 1.0 / (c * c)
    w = 0.5 * Phi * Phi + Phid * Phid * ee
    Lambda1 = k.k1 + w * sec2
    Lambda3 = (Phi * Phid + 2.0 * Phid * Phidd * ee + 2.0 * Phid * Phid * dot(e1, e1d)) * sec2
    if not violation:
        Lambda3 += 2.0 * math.pi * w * sec2 * math.tan(chi1) * dot(z1, z1d) / g2
    alpha1 = (xd_d[0] - Lambda1 * e1[0], xd_d[1] - Lambda1 * e1[1], xd_d[2] - Lambda1 * e1[2])
    alpha1_dot = (xdd_d[0] - Lambda1 * e1d[0] - Lambda3 * e1[0],
                  xdd_d[1] - Lambda1 * e1d[1] - Lambda3 * e1[1],
                  xdd_d[2] - Lambda1 * e1d[2] - Lambda3 * e1[2])
    return VirtualControl(e1, z1, Phi, rho, violation, Lambda1, Lambda3, alpha1, alpha1_dot)


@jit
def ppc_kernel(k: PpcConstants, mem: PpcMemory, t_s: float, dt_s: float, q: Vec3, qd: Vec3,
               ref):
    """One sample of the PC, eqs. (11)-(20) (see the module docstring for the sampled rule).

    Parameters
    ----------
    k : the law's constants.
    mem : the memory of the previous sample (:class:`PpcMemory`).
    t_s : time [s].
    dt_s : time since the previous sample [s] (0 at the first).
    q : (3,) measured positions [rad].
    qd : (3,) measured velocities [rad/s].
    ref : the reference sample (x_d, xd_d, xdd_d) at t_s, each (3,).

    Returns
    -------
    (u [N m] (3,), mem', diagnostics in the ``DIAG_FIELDS`` layout).
    """
    xi, kappa_hat, xi_dot, kappa_in = mem.xi, mem.kappa_hat, mem.xi_dot, mem.kappa_in
    violations, changes, sign0, offset = mem.violations, mem.sign_changes, mem.sign, mem.offset
    if not mem.started:                        # first sample: remember the initial offset
        x0 = ref[0]
        offset = (q[0] - x0[0], q[1] - x0[1], q[2] - x0[2])
    else:                                      # adaptive states advanced with held rates
        decay = math.exp(-k.sigma * dt_s)
        kappa_hat = decay * kappa_hat + (1.0 - decay) * kappa_in / k.sigma
        xi += dt_s * xi_dot
    e1, z1, Phi, rho, violation, Lambda1, Lambda3, alpha1, a1d = virtual_control(
        k, offset, t_s, q, qd, ref)
    e2 = sub(qd, alpha1)                                        # (11)
    nqd = math.sqrt(dot(qd, qd))
    phi = nqd * nqd + nqd + 1.0 + 1.0                           # (7), (8)
    Lambda2 = 0.5 * kappa_hat * phi * phi + 0.5 * dot(a1d, a1d) + k.k2   # (15)
    alpha2 = scale(Lambda2, e2)
    N = nussbaum(k.nussbaum, xi)                                # (19)
    s = 1.0              # the sampled gain limit of ppc_limited (0 in the paper's law)
    if k.sampled_gain_limit > 0.0 and mem.started:
        g_h = abs(N) * Lambda2 * dt_s
        if g_h > k.sampled_gain_limit:
            s = k.sampled_gain_limit / g_h
    u, saturated = saturate(scale(N * s if s != 1.0 else N, alpha2), k.limits)   # (14)
    e2e2 = dot(e2, e2)
    xi_dot = dot(e2, alpha2)                                    # (20)
    if s != 1.0:
        xi_dot *= s
    if k.xi_dead_zone > 0.0 and e2e2 <= k.xi_dead_zone * k.xi_dead_zone:   # ppc_deadzone
        xi_dot = 0.0
    kappa_in = 0.5 * e2e2 * phi * phi                           # (16), input part
    if violation:
        violations += 1.0
    if math.copysign(1.0, N) != sign0 and N != 0.0:
        changes += 1.0
        sign0 = -sign0
    if k.shape_reference:      # reported against x_d itself; only a shaped reference differs
        e1 = sub(q, ref[0])
    mem = PpcMemory(xi, kappa_hat, True, xi_dot, kappa_in, violations, changes, sign0, offset)
    d = diag_tuple(e1, norm_e1=math.sqrt(dot(e1, e1)), saturated=saturated,
                   norm_z1=math.sqrt(dot(z1, z1)), Phi=Phi, kappa_hat=kappa_hat, xi=xi, N_xi=N,
                   gamma1=k.gamma1, violation=violation, violations=violations,
                   sign_changes=changes,
                   extra=PpcExtra(Lambda1=Lambda1, Lambda2=Lambda2,
                                  norm_e2=math.sqrt(e2e2), xi_dot=xi_dot))
    return u, mem, d


class Ppc(KernelLaw):
    """The proposed controller, eqs. (9)-(20) as printed (law ``ppc``); see the module
    docstring for the equations and the sampled rule."""

    kernel = staticmethod(ppc_kernel)
    EXTRA = PpcExtra._fields

    def __init__(self, gains: PpcGains = PpcGains(), trajectory: Trajectory = SLOW) -> None:
        super().__init__(gains, trajectory)

    def kernel_constants(self) -> PpcConstants:
        g = self.gains
        return PpcConstants(float(g.k1), float(g.k2), float(g.gamma1), float(g.sigma),
                            float(g.settling_time_s), float(g.n_bar + g.nu),
                            NUSSBAUM_CODE[g.nussbaum], float(g.barrier_rho_max),
                            limits_or_inf(g.torque_limits), shape_reference=False,
                            sampled_gain_limit=0.0, xi_dead_zone=0.0, feedforward=True)

    def initial_memory(self) -> PpcMemory:
        g = self.gains
        sign0 = math.copysign(1.0, NUSSBAUM[g.nussbaum](float(g.xi0)))
        return PpcMemory(float(g.xi0), float(g.kappa_hat0), False, 0.0, 0.0, 0.0, 0.0, sign0,
                         (0.0, 0.0, 0.0))

    @property
    def xi(self) -> float:
        """The Nussbaum argument xi (20)."""
        return self.memory.xi

    @property
    def kappa_hat(self) -> float:
        """The adaptive estimate kappa_hat (16)."""
        return self.memory.kappa_hat

    def _offset(self) -> Vec3:
        return self.memory.offset

    def reference(self, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
        """The reference the law tracks at t_s, given its trajectory's sample there (after the
        first sample for a shaped one)."""
        return reference(self.constants, self._offset(), float(t_s), self.trajectory(t_s))

    def virtual_control(self, t_s: float, q: Vec3, qd: Vec3) -> VirtualControl:
        """Eqs. (9)-(13), (17) at t_s for its trajectory's sample there: everything up to
        alpha1 and its derivative (no state change)."""
        return VirtualControl(*virtual_control(self.constants, self._offset(), float(t_s),
                                               floats3(q), floats3(qd), self.trajectory(t_s)))


class PpcDeadZone(Ppc):
    """``ppc_deadzone``: the PC with xi held while |e2| <= ``xi_dead_zone`` (not the paper's
    eq. (20); why, and what it costs: the module docstring)."""

    def __init__(self, gains: PpcDeadZoneGains = PpcDeadZoneGains(),
                 trajectory: Trajectory = SLOW) -> None:
        super().__init__(gains, trajectory)

    def kernel_constants(self) -> PpcConstants:
        return super().kernel_constants()._replace(xi_dead_zone=float(self.gains.xi_dead_zone))


class PpcLimited(Ppc):
    """``ppc_limited``: the PC with u and xi_dot scaled so that |N| Lambda2 h <=
    ``sampled_gain_limit`` (not in the paper; why: the module docstring)."""

    def __init__(self, gains: PpcLimitedGains = PpcLimitedGains(),
                 trajectory: Trajectory = SLOW) -> None:
        super().__init__(gains, trajectory)

    def kernel_constants(self) -> PpcConstants:
        return super().kernel_constants()._replace(
            sampled_gain_limit=float(self.gains.sampled_gain_limit))


class PpcShaped(Ppc):
    """``ppc_shaped``: the PC tracking the shaped reference x_d + beta(t) (q(0) - x_d(0)) (not
    in the paper; the module docstring's "Reference shaping"). Where q(0) = x_d(0) it is the
    paper's law, sample for sample."""

    def kernel_constants(self) -> PpcConstants:
        return super().kernel_constants()._replace(shape_reference=True)


class PpcNoFeedforward(Ppc):
    """``ppc_no_feedforward``: the PC given x_d without its derivatives (an experiment of the
    report's "why our numbers differ", not a law to use)."""

    def kernel_constants(self) -> PpcConstants:
        return super().kernel_constants()._replace(feedforward=False)
