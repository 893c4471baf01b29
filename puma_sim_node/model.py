r"""Closed-form rigid-body model of the PUMA 560, first three joints (wrist locked).

.. math:: M(q)\,\ddot q + C(q,\dot q)\,\dot q + G(q) = \tau

============  ==========================================  =======  ==========
symbol        meaning                                     shape    unit
============  ==========================================  =======  ==========
q             joint positions                             (3,)     rad
qd            joint velocities :math:`\dot q`             (3,)     rad/s
tau           joint-side torque                           (3,)     N m
M             inertia matrix, symmetric positive definite (3, 3)   kg m^2
C             Coriolis/centripetal matrix (Christoffel)   (3, 3)   kg m^2/s
G             gravity load, the torque that holds the arm (3,)     N m
V             potential energy, :math:`\nabla V = G`      scalar   J
============  ==========================================  =======  ==========

The constants are the published nominal values of Armstrong, Khatib & Burdick (1986), see
:data:`NOMINAL`. The structure follows ``shared/reference/puma560_3dof.md`` (with the ``I12 cos q3``
correction in ``m22``). C is built from the Christoffel symbols of M, so that
:math:`\dot M - 2C` is skew-symmetric and the unforced, frictionless arm conserves
:math:`E = \tfrac12 \dot q^T M \dot q + V`.

The hot path works on plain floats (3x3 numpy arithmetic is 10-30x slower than scalar code at
this size), compiled by numba (:mod:`graph_common.compiling`); the public functions wrap it in numpy
arrays. No rclpy, no I/O.

References
----------
B. Armstrong, O. Khatib, J. Burdick, "The explicit dynamic model and inertial parameters of the
PUMA 560 arm", Proc. IEEE ICRA 1986, pp. 510-518.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from graph_common.compiling import jit
from puma_sim_node.robot import TORQUE_LIMITS_NM

__all__ = [
    "PumaParams", "NOMINAL", "TOLERANCE", "INERTIAL_FIELDS", "GRAVITY_FIELDS", "POTENTIAL_OFFSET_J",
    "mass_matrix", "mass_matrix_derivatives", "coriolis", "coriolis_matrix", "gravity",
    "potential", "kinetic_energy", "forward_dynamics",
]


class PumaParams(NamedTuple):
    """Constants of the explicit model. SI units throughout.

    A NamedTuple (immutable; ``_replace`` to change fields) so that the compiled kernels take it
    as it is.

    Source: Armstrong, Khatib & Burdick, ICRA 1986 (values and tolerances as transcribed in
    ``shared/reference/puma560_3dof.md``, 2026-12-14). I* and Im* in kg m^2 (Im* are rotor plus
    drive inertias referred to the joint side); g* in N m (mass x 9.81 m/s^2 x lever arm folded in).
    """

    I1: float = 1.43
    I2: float = 1.75
    I3: float = 1.38
    I4: float = 0.69
    I5: float = 0.372
    I6: float = 0.333
    I7: float = 0.298
    I8: float = -0.134
    I9: float = 0.0238
    I10: float = -0.0213
    I11: float = -0.0142
    I12: float = -0.011
    I13: float = -0.00379
    I15: float = 0.00125
    I16: float = 0.00124
    I18: float = 0.000431
    I21: float = -0.0001
    I22: float = -0.000058
    Im1: float = 1.14
    Im2: float = 4.71
    Im3: float = 0.827
    g1: float = -37.2
    g2: float = -8.44
    g3: float = 1.02
    g4: float = 0.249
    g5: float = -0.0282

    def as_dict(self) -> dict[str, float]:
        """Field name -> value, in declaration order."""
        return dict(self._asdict())


NOMINAL = PumaParams()

#: PUMA 560 maximum joint torques, joints 1-3 [N m] (:data:`puma_sim_node.robot.TORQUE_LIMITS_NM`)
PUMA560_TORQUE_LIMITS_NM = TORQUE_LIMITS_NM

# Published tolerances (same source). I21 is published without one: 0 means "not perturbed".
TOLERANCE = PumaParams(
    I1=0.05, I2=0.07, I3=0.05, I4=0.02, I5=0.031, I6=0.016, I7=0.029, I8=0.014, I9=0.012,
    I10=0.0022, I11=0.0070, I12=0.0011, I13=0.0009, I15=0.0003, I16=0.0003, I18=0.00013,
    I21=0.0, I22=0.000015, Im1=0.27, Im2=0.54, Im3=0.093,
    g1=0.5, g2=0.20, g3=0.50, g4=0.025, g5=0.0056,
)

#: The constants that enter M (the inertia uncertainty of scenario 5 perturbs these only).
INERTIAL_FIELDS: tuple[str, ...] = tuple(
    name for name in PumaParams._fields if name.startswith("I"))
#: The gravity constants (drawn too only where a scenario asks for it).
GRAVITY_FIELDS: tuple[str, ...] = tuple(
    name for name in PumaParams._fields if name.startswith("g"))


def _potential_offset(p: PumaParams) -> float:
    return math.hypot(p.g1, p.g3) + math.hypot(p.g2 + p.g5, p.g4)


#: Constant added to V so that min V = 0 for the nominal arm (hanging down), 45.686 J.
POTENTIAL_OFFSET_J = _potential_offset(NOMINAL)


# ----------------------------------------------------------------------------- float kernels
@jit
def mass_kernel(p: PumaParams, q2: float, q3: float) -> tuple[float, float, float, float, float,
                                                            float]:
    """Unique entries (m11, m12, m13, m22, m23, m33) of M at joint angles (q2, q3) [rad] for
    the constants ``p`` (M does not depend on q1)."""
    s2, c2 = math.sin(q2), math.cos(q2)
    s3, c3 = math.sin(q3), math.cos(q3)
    s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
    m11 = (p.Im1 + p.I1 + p.I3 * c2 * c2 + (p.I7 + p.I21) * s23 * s23 + p.I10 * s23 * c23
           + p.I11 * s2 * c2
           + 2.0 * (p.I5 * c2 * s23 + p.I12 * c2 * c23 + p.I15 * s23 * s23 + p.I16 * c2 * s23
                    + p.I22 * s23 * c23))
    i8 = p.I8 - p.I18
    m13 = i8 * c23 + p.I13 * s23
    m12 = p.I4 * s2 + p.I9 * c2 + m13
    m22 = p.Im2 + p.I2 + p.I6 + 2.0 * (p.I5 * s3 + p.I12 * c3 + p.I15 + p.I16 * s3)
    m23 = p.I6 + 2.0 * p.I15 + (p.I5 + p.I16) * s3 + p.I12 * c3
    m33 = p.Im3 + p.I6 + 2.0 * p.I15
    return m11, m12, m13, m22, m23, m33


@jit
def _mass_partials(p: PumaParams, q2: float, q3: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Unique entries of dM/dq2 and dM/dq3 (M does not depend on q1)."""
    s2, c2 = math.sin(q2), math.cos(q2)
    s3, c3 = math.sin(q3), math.cos(q3)
    s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
    c2q, s2q = math.cos(2.0 * (q2 + q3)), math.sin(2.0 * (q2 + q3))  # cos/sin 2(q2+q3)
    c2q3, s2q3 = math.cos(2.0 * q2 + q3), math.sin(2.0 * q2 + q3)
    i516 = p.I5 + p.I16
    i8 = p.I8 - p.I18
    sc = (p.I7 + p.I21 + 2.0 * p.I15) * s2q  # 2 (I7 + I21 + 2 I15) s23 c23
    d11_2 = (-p.I3 * 2.0 * s2 * c2 + sc + p.I10 * c2q + p.I11 * math.cos(2.0 * q2)
             + 2.0 * (i516 * c2q3 - p.I12 * s2q3 + p.I22 * c2q))
    d11_3 = sc + p.I10 * c2q + 2.0 * (i516 * c2 * c23 - p.I12 * c2 * s23 + p.I22 * c2q)
    d13 = -i8 * s23 + p.I13 * c23            # d m13/dq2 = d m13/dq3
    d12_2 = p.I4 * c2 - p.I9 * s2 + d13
    d23_3 = i516 * c3 - p.I12 * s3
    return ((d11_2, d12_2, d13, 0.0, 0.0, 0.0),
            (d11_3, d13, d13, 2.0 * d23_3, d23_3, 0.0))


@jit
def sym_mul(m: tuple[float, ...], x0: float, x1: float, x2: float) -> tuple[float, float, float]:
    """y = S x for the symmetric S whose unique entries (s11, s12, s13, s22, s23, s33) are
    ``m``, and x = (x0, x1, x2)."""
    return (m[0] * x0 + m[1] * x1 + m[2] * x2,
            m[1] * x0 + m[3] * x1 + m[4] * x2,
            m[2] * x0 + m[4] * x1 + m[5] * x2)


@jit
def coriolis_kernel(p: PumaParams, q2: float, q3: float, qd0: float, qd1: float,
                    qd2: float) -> tuple[float, float, float]:
    """C(q, qd) qd from the Christoffel symbols: Mdot qd - 1/2 [qd^T (dM/dq_k) qd]_k, for the
    constants ``p`` at angles (q2, q3) [rad] and rates qd = (qd0, qd1, qd2) [rad/s]."""
    d2, d3 = _mass_partials(p, q2, q3)
    a = sym_mul(d2, qd0, qd1, qd2)  # (dM/dq2) qd
    b = sym_mul(d3, qd0, qd1, qd2)  # (dM/dq3) qd
    qa = qd0 * a[0] + qd1 * a[1] + qd2 * a[2]
    qb = qd0 * b[0] + qd1 * b[1] + qd2 * b[2]
    return (a[0] * qd1 + b[0] * qd2,
            a[1] * qd1 + b[1] * qd2 - 0.5 * qa,
            a[2] * qd1 + b[2] * qd2 - 0.5 * qb)


@jit
def gravity_kernel(p: PumaParams, q2: float, q3: float) -> tuple[float, float, float]:
    """G(q) [N m] for the constants ``p`` at angles (q2, q3) [rad] (G does not depend on q1)."""
    s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
    g3 = (p.g2 + p.g5) * s23 + p.g4 * c23
    return 0.0, p.g1 * math.cos(q2) + p.g3 * math.sin(q2) + g3, g3


@jit
def _solve_sym(m: tuple[float, ...], r0: float, r1: float, r2: float) -> tuple[float, float, float]:
    """x = S^-1 r for a symmetric positive-definite 3x3 S, by LDL^T (no pivoting needed)."""
    m11, m12, m13, m22, m23, m33 = m
    l21 = m12 / m11
    l31 = m13 / m11
    d2 = m22 - l21 * m12
    l32 = (m23 - l31 * m12) / d2
    d3 = m33 - l31 * m13 - l32 * (m23 - l31 * m12)
    y1 = r1 - l21 * r0
    y2 = r2 - l31 * r0 - l32 * y1
    x2 = y2 / d3
    x1 = y1 / d2 - l32 * x2
    x0 = r0 / m11 - l21 * x1 - l31 * x2
    return x0, x1, x2


@jit
def accel_kernel(p: PumaParams, q: tuple[float, float, float], qd: tuple[float, float, float],
                 tau: tuple[float, float, float]) -> tuple[float, float, float]:
    """qdd = M^-1 (tau - C qd - G) on floats, for the constants ``p``, state (q, qd) and
    torque tau [N m]."""
    q2, q3 = q[1], q[2]
    c = coriolis_kernel(p, q2, q3, qd[0], qd[1], qd[2])
    g = gravity_kernel(p, q2, q3)
    return _solve_sym(mass_kernel(p, q2, q3), tau[0] - c[0] - g[0], tau[1] - c[1] - g[1],
                      tau[2] - c[2] - g[2])


# ----------------------------------------------------------------------------- public numpy API
def _unpack(m: tuple[float, ...]) -> np.ndarray:
    m11, m12, m13, m22, m23, m33 = m
    return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])


def _vec3(x: object, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {a.shape}")
    return a


def mass_matrix(q: np.ndarray, params: PumaParams = NOMINAL) -> np.ndarray:
    """Inertia matrix M(q).

    Parameters
    ----------
    q : (3,) joint positions [rad].
    params : model constants.

    Returns
    -------
    (3, 3) symmetric positive-definite matrix [kg m^2].
    """
    q = _vec3(q, "q")
    return _unpack(mass_kernel(params, float(q[1]), float(q[2])))


def mass_matrix_derivatives(q: np.ndarray, params: PumaParams = NOMINAL) -> np.ndarray:
    """Partial derivatives dM/dq_i.

    Parameters
    ----------
    q : (3,) joint positions [rad].
    params : model constants.

    Returns
    -------
    (3, 3, 3) array D with D[i] = dM/dq_i [kg m^2/rad]; D[0] = 0.
    """
    q = _vec3(q, "q")
    d2, d3 = _mass_partials(params, float(q[1]), float(q[2]))
    return np.stack([np.zeros((3, 3)), _unpack(d2), _unpack(d3)])


def coriolis_matrix(q: np.ndarray, qd: np.ndarray, params: PumaParams = NOMINAL) -> np.ndarray:
    r"""Coriolis/centripetal matrix from the Christoffel symbols of M.

    .. math:: \Gamma_{ijk} = \tfrac12(\partial_i m_{kj} + \partial_j m_{ki} - \partial_k m_{ij}),
              \quad C_{kj} = \sum_i \Gamma_{ijk}\,\dot q_i

    Parameters
    ----------
    q : (3,) joint positions [rad].
    qd : (3,) joint velocities [rad/s].
    params : model constants.

    Returns
    -------
    (3, 3) matrix C [kg m^2/s], with :math:`\dot M - 2C` skew-symmetric.
    """
    qd = _vec3(qd, "qd")
    D = mass_matrix_derivatives(q, params)   # D[i, a, b] = d m_ab / d q_i
    return 0.5 * (np.einsum("i,ikj->kj", qd, D) + np.einsum("i,jki->kj", qd, D)
                  - np.einsum("i,kij->kj", qd, D))


def coriolis(q: np.ndarray, qd: np.ndarray, params: PumaParams = NOMINAL) -> np.ndarray:
    """Coriolis/centripetal torque vector C(q, qd) qd.

    Parameters
    ----------
    q : (3,) joint positions [rad].
    qd : (3,) joint velocities [rad/s].
    params : model constants.

    Returns
    -------
    (3,) torque [N m].
    """
    q, qd = _vec3(q, "q"), _vec3(qd, "qd")
    return np.array(coriolis_kernel(params, float(q[1]), float(q[2]), *map(float, qd)))


def gravity(q: np.ndarray, params: PumaParams = NOMINAL) -> np.ndarray:
    """Gravity load G(q): the joint torque that holds the arm still.

    Parameters
    ----------
    q : (3,) joint positions [rad].
    params : model constants.

    Returns
    -------
    (3,) torque [N m]; G = dV/dq.
    """
    q = _vec3(q, "q")
    return np.array(gravity_kernel(params, float(q[1]), float(q[2])))


def potential(q: np.ndarray, params: PumaParams = NOMINAL) -> float:
    """Potential energy V(q) [J], with the constant chosen so that min V = 0.

    Parameters
    ----------
    q : (3,) joint positions [rad].
    params : model constants.
    """
    q = _vec3(q, "q")
    q2, q3 = float(q[1]), float(q[2])
    p = params
    return (p.g1 * math.sin(q2) - p.g3 * math.cos(q2) - (p.g2 + p.g5) * math.cos(q2 + q3)
            + p.g4 * math.sin(q2 + q3) + _potential_offset(p))


def kinetic_energy(q: np.ndarray, qd: np.ndarray, params: PumaParams = NOMINAL) -> float:
    """Kinetic energy 1/2 qd^T M(q) qd [J].

    Parameters
    ----------
    q : (3,) joint positions [rad].
    qd : (3,) joint velocities [rad/s].
    params : model constants.
    """
    qd = _vec3(qd, "qd")
    return float(0.5 * qd @ mass_matrix(q, params) @ qd)


def forward_dynamics(q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                     params: PumaParams = NOMINAL) -> np.ndarray:
    r"""Joint accelerations :math:`\ddot q = M^{-1}(\tau - C\dot q - G)` (no friction).

    Parameters
    ----------
    q : (3,) joint positions [rad].
    qd : (3,) joint velocities [rad/s].
    tau : (3,) joint torque [N m].
    params : model constants.

    Returns
    -------
    (3,) accelerations [rad/s^2].
    """
    q, qd, tau = _vec3(q, "q"), _vec3(qd, "qd"), _vec3(tau, "tau")
    return np.array(accel_kernel(params, tuple(map(float, q)), tuple(map(float, qd)),
                           tuple(map(float, tau))))
