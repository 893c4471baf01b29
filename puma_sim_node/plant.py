r"""The simulated plant: rigid body + friction/disturbance + inertia uncertainty, RK4 stepping.

.. math:: M(q)\ddot q = u_a - C(q,\dot q)\dot q - F(\dot q) - G(q) - \tau_d(t)   \qquad (1)

============  ===============================================  ======  ======
symbol        meaning                                          shape   unit
============  ===============================================  ======  ======
u_a           actuator torque applied to the joints            (3,)    N m
F + tau_d     friction and disturbance of the paper's Sec. 4   (3,)    N m
h             control period, torque held over it (ZOH)        scalar  s
============  ===============================================  ======  ======

Friction and disturbance (paper, Section 4, taken from its ref. [4]) as printed:

.. math:: F + \tau_d = \begin{bmatrix} 0.5\dot q_1 + \sin 3q_1 + 0.5\sin\dot q_1 \\
          1.3\dot q_2 - 1.8\sin 2q_2 + 1.1\sin\dot q_2 \\
          -1.8\dot q_3 + 2\sin 3q_3 + 0.15\sin\dot q_3 \end{bmatrix}

Note: the joint-3 viscous term is printed as ``-1.8 qd3`` (negative damping, energy is injected);
it is implemented as printed. It is a state function, so the "disturbance" is deterministic.

Inertia uncertainty (paper scenario 5): from ``time_s`` on, the plant uses inertial constants drawn
once, ``I_j ~ N(nominal_j, (scale * tolerance_j)^2)``, redrawn until M(q) is positive definite on a
check grid (see :func:`draw_uncertain_params`). Gravity constants are left nominal: the paper
perturbs "the inertia matrix".
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graph_common.compiling import Direct, floats3, jit
from puma_sim_node.model import (GRAVITY_FIELDS, INERTIAL_FIELDS, NOMINAL, TOLERANCE, PumaParams, accel_kernel,
                                 mass_kernel)

__all__ = ["PlantState", "PlantConfig", "friction_disturbance", "draw_uncertain_params",
           "min_mass_eigenvalue", "step", "advance", "acceleration", "params_in_force",
           "healthy", "healthy_rows", "state_healthy", "Vec3"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class PlantState:
    """Everything the plant remembers: time [s], q [rad], qd [rad/s]; RK4 keeps no other memory."""

    t_s: float
    q: Vec3
    qd: Vec3


@dataclass(frozen=True)
class PlantConfig:
    """Constant plant description; mutable data lives in :class:`PlantState`."""

    params: PumaParams = NOMINAL
    friction: bool = True                   # the paper's F(qd) + tau_d, switchable for physics tests
    substeps: int = 1                       # RK4 substeps per control period
    uncertain_params: PumaParams | None = None   # used from uncertainty_time_s on
    uncertainty_time_s: float = math.inf

    def __post_init__(self) -> None:
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")

    def params_at(self, t_s: float) -> PumaParams:
        """The constants in force at time t_s (:func:`params_in_force`)."""
        unc = self.uncertain_params
        return params_in_force.py_func(self.params, self.params if unc is None else unc,
                                       math.inf if unc is None else self.uncertainty_time_s,
                                       t_s)


@jit
def params_in_force(p_nom: PumaParams, p_unc: PumaParams, t_unc: float,
                    t_s: float) -> PumaParams:
    """The inertia-uncertainty switch, the one spelling the plant node and the closed loop
    use: the constants in force at time ``t_s`` [s] are ``p_unc`` from ``t_unc`` [s] on
    (inf: never), ``p_nom`` before."""
    return p_unc if t_s >= t_unc else p_nom


@jit
def friction_disturbance(q: Vec3, qd: Vec3) -> Vec3:
    """F(qd) + tau_d of the paper's Section 4, as printed [N m], at joint angles q [rad] and
    rates qd [rad/s] (see the module docstring)."""
    return (0.5 * qd[0] + math.sin(3.0 * q[0]) + 0.5 * math.sin(qd[0]),
            1.3 * qd[1] - 1.8 * math.sin(2.0 * q[1]) + 1.1 * math.sin(qd[1]),
            -1.8 * qd[2] + 2.0 * math.sin(3.0 * q[2]) + 0.15 * math.sin(qd[2]))


def min_mass_eigenvalue(params: PumaParams, grid: int = 24) -> float:
    """Smallest eigenvalue of M(q) over a lattice of (q2, q3) in [-pi, pi)^2 [kg m^2].

    M does not depend on q1, so the lattice covers every configuration up to its resolution.

    Parameters
    ----------
    params : the constants whose M is checked.
    grid : points per axis of the (q2, q3) lattice.
    """
    angles = np.linspace(-math.pi, math.pi, grid, endpoint=False)
    lo = math.inf
    for q2 in angles:
        for q3 in angles:
            m11, m12, m13, m22, m23, m33 = mass_kernel(params, float(q2), float(q3))
            M = np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])
            lo = min(lo, float(np.linalg.eigvalsh(M)[0]))
    return lo


def draw_uncertain_params(rng: np.random.Generator, scale: float,
                          nominal: PumaParams = NOMINAL, max_tries: int = 1000,
                          gravity: bool = False) -> PumaParams:
    """Draw inertial constants ~ N(nominal, (scale * published tolerance)^2) until M(q) is PD.

    Parameters
    ----------
    rng : the generator to draw from (seed it for reproducibility).
    scale : multiplier on the published tolerances, >= 0.
    nominal : the mean.
    max_tries : give up after this many non-positive-definite draws.
    gravity : also draw the gravity constants g1..g5 (after the inertial ones, from the same
        generator; beyond the paper's scenario 5, which perturbs the inertia matrix only).

    Returns
    -------
    The drawn constants; the gravity constants keep their nominal values unless ``gravity``.
    """
    if not (scale >= 0.0 and math.isfinite(scale)):
        raise ValueError(f"uncertainty scale must be finite and >= 0, got {scale!r}")
    for _ in range(max_tries):
        names = INERTIAL_FIELDS + (GRAVITY_FIELDS if gravity else ())
        drawn = {name: float(rng.normal(getattr(nominal, name), scale * getattr(TOLERANCE, name)))
                 for name in names}
        candidate = nominal._replace(**drawn)
        if min_mass_eigenvalue(candidate) > 0.0:
            return candidate
    raise RuntimeError(f"no positive-definite draw in {max_tries} tries at scale {scale}")


@jit
def acceleration(p: PumaParams, friction: bool, q: Vec3, qd: Vec3, tau: Vec3) -> Vec3:
    """q̈ [rad/s²] of the arm of constants ``p`` at positions ``q`` [rad] and rates ``qd``
    [rad/s] under the applied torque ``tau`` [N m], with the paper's F(qd) + τ_d when
    ``friction``: the rate the RK4 step integrates."""
    if friction:
        f = friction_disturbance(q, qd)
        tau = (tau[0] - f[0], tau[1] - f[1], tau[2] - f[2])
    return accel_kernel(p, q, qd, tau)


@jit
def _rk4(p: PumaParams, friction: bool, q: Vec3, qd: Vec3, tau: Vec3,
         h: float) -> tuple[Vec3, Vec3]:
    """One classical Runge-Kutta step of (q, qd) with torque held."""
    h2 = 0.5 * h
    a1 = acceleration(p, friction, q, qd, tau)
    q2 = (q[0] + h2 * qd[0], q[1] + h2 * qd[1], q[2] + h2 * qd[2])
    v2 = (qd[0] + h2 * a1[0], qd[1] + h2 * a1[1], qd[2] + h2 * a1[2])
    a2 = acceleration(p, friction, q2, v2, tau)
    q3 = (q[0] + h2 * v2[0], q[1] + h2 * v2[1], q[2] + h2 * v2[2])
    v3 = (qd[0] + h2 * a2[0], qd[1] + h2 * a2[1], qd[2] + h2 * a2[2])
    a3 = acceleration(p, friction, q3, v3, tau)
    q4 = (q[0] + h * v3[0], q[1] + h * v3[1], q[2] + h * v3[2])
    v4 = (qd[0] + h * a3[0], qd[1] + h * a3[1], qd[2] + h * a3[2])
    a4 = acceleration(p, friction, q4, v4, tau)
    h6 = h / 6.0
    qn = (q[0] + h6 * (qd[0] + 2.0 * v2[0] + 2.0 * v3[0] + v4[0]),
          q[1] + h6 * (qd[1] + 2.0 * v2[1] + 2.0 * v3[1] + v4[1]),
          q[2] + h6 * (qd[2] + 2.0 * v2[2] + 2.0 * v3[2] + v4[2]))
    vn = (qd[0] + h6 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0]),
          qd[1] + h6 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1]),
          qd[2] + h6 * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2]))
    return qn, vn


@jit
def advance(p: PumaParams, friction: bool, substeps: int, q: Vec3, qd: Vec3, tau: Vec3,
            dt_s: float) -> tuple[Vec3, Vec3]:
    """(q, qd) after one control period of ``substeps`` RK4 steps with the torque held.

    The compiled core of :func:`step` (no checks; the closed-loop kernel calls it directly).

    Parameters
    ----------
    p : the constants in force.
    friction : include the paper's F(qd) + tau_d.
    substeps : RK4 steps per period, >= 1.
    q : (3,) positions at the start of the period [rad].
    qd : (3,) velocities at the start of the period [rad/s].
    tau : (3,) applied torque [N m].
    dt_s : the period h [s].
    """
    h = dt_s / substeps
    for _ in range(substeps):
        q, qd = _rk4(p, friction, q, qd, tau, h)
    return q, qd


@jit
def healthy(q, qd, max_speed: float) -> bool:
    """The one divergence test, which the plant node, the compiled and the Python closed loop
    and the scoring all call: every q_j and q̇_j finite and every |q̇_j| <= ``max_speed``
    [rad/s]. ``q``, ``qd``: 3-tuples or 3-arrays."""
    for j in range(3):
        if not (math.isfinite(q[j]) and math.isfinite(qd[j])) or abs(qd[j]) > max_speed:
            return False
    return True


@jit
def healthy_rows(q: np.ndarray, qd: np.ndarray, max_speed: float) -> np.ndarray:
    """:func:`healthy` of each row of ``q`` and ``qd`` (n x 3) under ``max_speed``, as n
    booleans."""
    out = np.empty(q.shape[0], dtype=np.bool_)
    for k in range(q.shape[0]):
        out[k] = healthy(q[k], qd[k], max_speed)
    return out


def warm_up(config: PlantConfig) -> None:
    """Load (or compile) :func:`advance` for ``config``'s argument types and :func:`healthy`
    for a state's (see ``compiling``)."""
    zero = (0.0, 0.0, 0.0)
    advance(config.params, bool(config.friction), int(config.substeps), zero, zero, zero, 1e-3)
    state_healthy(PlantState(0.0, zero, zero), 1.0)


_ADVANCE = Direct(advance)           # per sample from the plant node: no dispatch
_HEALTHY = Direct(healthy)


def state_healthy(state: PlantState, max_speed: float) -> bool:
    """:func:`healthy` of ``state`` under ``max_speed`` [rad/s], called per sample from Python
    (the plant node) without numba's dispatch."""
    return _HEALTHY(state.q, state.qd, max_speed)


def step(state: PlantState, tau: Vec3, dt_s: float, config: PlantConfig) -> PlantState:
    """Advance the plant by one control period with the torque held (zero-order hold).

    Parameters
    ----------
    state : state at the start of the period.
    tau : (3,) applied joint torque u_a [N m], held over the period.
    dt_s : control period h [s], > 0.
    config : plant description; ``config.substeps`` RK4 steps of dt_s / substeps each.

    Returns
    -------
    The state at t + dt_s. The constants in force are those at the start of the period.
    """
    if not dt_s > 0.0 or not math.isfinite(dt_s):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
    tau = floats3(tau)
    if not all(math.isfinite(x) for x in tau):
        raise ValueError(f"tau must be finite, got {tau}")
    q, qd = _ADVANCE(config.params_at(state.t_s), bool(config.friction), config.substeps,
                    floats3(state.q), floats3(state.qd), tau, float(dt_s))
    return PlantState(state.t_s + dt_s, q, qd)
