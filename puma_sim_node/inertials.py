"""The links' masses, centres of mass and inertias of the URDF, derived from the lumped constants
of the model (:class:`puma_sim_node.model.PumaParams`), so that a rigid-body library built
from the published ``/robot_description`` has the simulated robot's dynamics.

Frames are the URDF's (Craig's modified DH, :mod:`puma_sim_node.robot`): link i's
frame at joint i, z along its axis. For link i, m_i is its mass, h_i = m_i c_i its first moment
and J_i its inertia about its frame's origin. Writing the kinetic and potential energy of the
three links in these frames and matching them, term by term, with M(q) and G(q) of the closed
form gives (D = d2 + d3, a2, d2 the lengths of :mod:`.robot`, g = 9.81 m/s^2):

==============================  ==================================================
closed-form term                rigid-body terms
==============================  ==================================================
m33 - Im3 = I6 + 2 I15          J3zz
m23 s3, c3: I5 + I16, I12       -a2 h3y, a2 h3x
m11 s23^2: I7 + I21 + 2 I15     J3xx - J3yy
m11 s23 c23: I10 + 2 I22        2 J3xy
m13 c23, s23: I8 - I18, I13     D h3y - J3yz, D h3x - J3xz
m22 - Im2 = I2 + ...            J2zz + m3 a2^2 (+ the link-3 terms above)
m11 c2^2: I3                    J2yy - J2xx + m3 a2^2
m11 s2 c2: I11                  2 J2xy
m12 c2: I9                      d2 h2y - J2yz
m12 s2: I4                      d2 h2x - J2xz + m3 a2 D + a2 h3z
m11 constant: I1 (Im1 apart)    J1zz + m2 d2^2 + 2 d2 h2z + J2xx + m3 D^2 + 2 D h3z + J3yy
G2 c2, s2: g1, g3               -g (h2x + m3 a2), g h2y
G3 s23, c23: g2 + g5, g4        g h3y, -g h3x
==============================  ==================================================

The rotor inertias Im1..Im3 are not a link's: a URDF cannot hold them, and a rigid-body library
adds them as armature (Pinocchio's ``model.armature``; :data:`ARMATURE`).

Every inertia term is met exactly. The gravity of link 3 cannot be: h3 appears both in the
m22 / m23 terms (from I5 + I16 and I12) and in G3 (from g2 + g5 and g4), and the published
constants, identified separately and rounded, do not agree on it (g h3y = -8.4796 N m from
I5 + I16 against g2 + g5 = -8.4682 N m; -g h3x = 0.2499 N m from I12 against g4 = 0.249 N m).
No rigid arm has both, so h3 is taken from the inertia terms and the URDF's G3 differs from the
model's by :func:`gravity_residual` (at most 0.011 N m, 0.13 % of |G3|).

The rest is free and chosen physically: the masses (link 2 17.4 kg, link 3 with the wrist
6.05 kg, as AKB), link 2's centre 0.10 m off its plane towards the base axis, link 3's 16.5 mm
along its axis, link 2's own inertia about its long axis and link 3's about its own; with these
every link's inertia about its centre of mass is positive definite and meets the triangle
inequality (tested). The wrist (AKB's links 4 to 6, 1.25 kg) is its own link in the URDF, a
5 cm sphere at the wrist centre, and link 3 holds the rest of the forearm's inertia, so that
the two together are the link 3 above.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from puma_sim_node.model import NOMINAL, PumaParams
from puma_sim_node.robot import A2, A3, D2, D3, D4, GRAVITY


#: The free choices (see the module docstring): masses [kg], link 2's centre of mass along z2
#: [m], link 3's first moment along z3 [kg m], link 2's inertia about its centre along x2 and
#: link 3's along y3 [kg m^2], link 1's mass [kg] (its centre on the axis: it enters no term).
M1, M2, M3 = 12.0, 17.4, 6.05
C2Z, H3Z = -0.10, 0.10
J2_CXX, J3_CYY = 0.22, 0.03
#: The wrist (links 4 to 6) as a sphere at the wrist centre: mass [kg], radius [m].
WRIST_MASS, WRIST_RADIUS = 1.25, 0.05


@dataclass(frozen=True)
class Inertial:
    """A URDF ``<inertial>``: mass [kg], centre of mass in the link's frame [m] and the
    inertia about it in the link's axes [kg m^2], (ixx, ixy, ixz, iyy, iyz, izz)."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]

    def matrix(self) -> np.ndarray:
        """The inertia about the centre of mass as a symmetric 3 x 3 matrix."""
        xx, xy, xz, yy, yz, zz = self.inertia
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _about_com(mass: float, first_moment: np.ndarray, j_origin: np.ndarray) -> Inertial:
    c = first_moment / mass
    jc = j_origin - mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    return Inertial(float(mass), tuple(float(x) for x in c),
                    (float(jc[0, 0]), float(jc[0, 1]), float(jc[0, 2]), float(jc[1, 1]),
                     float(jc[1, 2]), float(jc[2, 2])))


def _parallel(mass: float, r: np.ndarray) -> np.ndarray:
    return mass * (np.dot(r, r) * np.eye(3) - np.outer(r, r))


def link_inertials(p: PumaParams = NOMINAL) -> dict[str, Inertial]:
    """The ``<inertial>`` of each moving link of the URDF (``link1``, ``link2``, ``link3``,
    ``wrist``) from the constants ``p``, by the table of the module docstring."""
    d = D2 + D3
    h3 = np.array([p.I12 / A2, -(p.I5 + p.I16) / A2, H3Z])
    h2 = np.array([-p.g1 / GRAVITY - M3 * A2, p.g3 / GRAVITY, M2 * C2Z])
    j3yy = J3_CYY + (h3[0] ** 2 + h3[2] ** 2) / M3
    j3 = np.array([[j3yy + p.I7 + p.I21 + 2 * p.I15, (p.I10 + 2 * p.I22) / 2, d * h3[0] - p.I13],
                   [0.0, j3yy, d * h3[1] - (p.I8 - p.I18)],
                   [0.0, 0.0, p.I6 + 2 * p.I15]])
    j2xx = J2_CXX + (h2[1] ** 2 + h2[2] ** 2) / M2
    j2 = np.array([[j2xx, p.I11 / 2, D2 * h2[0] + M3 * A2 * d + A2 * h3[2] - p.I4],
                   [0.0, j2xx + p.I3 - M3 * A2 * A2, D2 * h2[1] - p.I9],
                   [0.0, 0.0, p.I2 - M3 * A2 * A2]])
    j2, j3 = np.triu(j2) + np.triu(j2, 1).T, np.triu(j3) + np.triu(j3, 1).T
    j1zz = p.I1 - (M2 * D2 * D2 + 2 * D2 * h2[2] + j2[0, 0] + M3 * d * d + 2 * d * h3[2]
                   + j3[1, 1])
    # the wrist's sphere at the wrist centre, (a3, -d4, 0) in link 3's frame; link 3 the rest
    r_w = np.array([A3, -D4, 0.0])
    i_w = 0.4 * WRIST_MASS * WRIST_RADIUS ** 2
    j3_rest = j3 - _parallel(WRIST_MASS, r_w) - i_w * np.eye(3)
    return {
        "link1": Inertial(M1, (0.0, 0.0, 0.0), (j1zz, 0.0, 0.0, j1zz, 0.0, j1zz)),
        "link2": _about_com(M2, h2, j2),
        "link3": _about_com(M3 - WRIST_MASS, h3 - WRIST_MASS * r_w, j3_rest),
        "wrist": Inertial(WRIST_MASS, (0.0, 0.0, 0.0), (i_w, 0.0, 0.0, i_w, 0.0, i_w)),
    }


def armature(p: PumaParams = NOMINAL) -> tuple[float, float, float]:
    """The rotor inertias (Im1, Im2, Im3) [kg m^2] of ``p``, joints 1 to 3: what a rigid-body
    library adds as armature (Pinocchio's ``model.armature``)."""
    return (p.Im1, p.Im2, p.Im3)


def gravity_residual(q: np.ndarray, p: PumaParams = NOMINAL) -> np.ndarray:
    """G(q) of the URDF's rigid arm minus the model's G(q) [N m] (3,): the part of link 3's
    gravity that the constants ``p`` do not agree on (see the module docstring); it enters
    G2 and G3 alike."""
    q = np.asarray(q, dtype=float)
    s23, c23 = math.sin(q[1] + q[2]), math.cos(q[1] + q[2])
    ds = -GRAVITY * (p.I5 + p.I16) / A2 - (p.g2 + p.g5)
    dc = -GRAVITY * p.I12 / A2 - p.g4
    r = ds * s23 + dc * c23
    return np.array([0.0, r, r])
