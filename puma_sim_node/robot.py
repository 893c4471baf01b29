"""The robot: one description of the 3-DOF PUMA 560 that the model, the URDF, the markers and
/tf read (as robotics-toolbox-python's ``Puma560`` keeps its arm in one class), no rclpy.

Frames are Armstrong, Khatib & Burdick's (Craig's modified DH), as in
``shared/reference/puma560_3dof.md``: a2 = 0.4318 m, d2 + d3 = 0.2435 - 0.0934 = 0.1501 m
(shoulder offset towards +y0), a3 = -0.0203 m, d4 = 0.4331 m. The dynamics' base frame is at
the shoulder; the viewer's ``world`` frame is the floor under the pedestal, :data:`PEDESTAL_M`
below it (visual only: the pedestal's height changes nothing in M, C or G).

==================  =====================================================================
name                what
==================  =====================================================================
A2, D2, D3, A3, D4  modified-DH lengths [m]
PEDESTAL_*          the pedestal (base_link): height [m], mass [kg], radius [m]
JOINTS              the URDF's joints: name -> (type, parent, child, origin xyz, rpy)
JOINT_LIMITS        joint ranges [deg] of joints 1 to 3
TORQUE_LIMITS_NM    maximum joint torques [N m] of joints 1 to 3
GRAVITY             standard gravity [m/s^2] behind the model's constants g1..g5
POSES               named joint poses [rad]
==================  =====================================================================

The lumped inertial constants are the model's (:data:`puma_sim_node.model.NOMINAL`), the links'
inertials derived from them :mod:`puma_sim_node.inertials`.
"""
from __future__ import annotations

import math

#: Modified-DH lengths [m] (AKB).
A2, D2, D3, A3, D4 = 0.4318, 0.2435, -0.0934, -0.0203, 0.4331
#: Height of the shoulder above the floor [m] (visual only).
PEDESTAL_M = 0.6604
#: The pedestal (base_link) as a solid cylinder: mass [kg], radius [m] (visual and inertial
#: only: it is fixed to the world and enters no term of the dynamics).
PEDESTAL_MASS, PEDESTAL_RADIUS = 30.0, 0.1
#: The URDF's joints: name -> (type, parent link, child link, origin xyz [m], origin rpy [rad]);
#: the revolute ones turn about their z axis. The one table behind the URDF and /tf.
JOINTS = {
    "world_base": ("fixed", "world", "base_link", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    "joint_1": ("revolute", "base_link", "link1", (0.0, 0.0, PEDESTAL_M), (0.0, 0.0, 0.0)),
    "joint_2": ("revolute", "link1", "link2", (0.0, D2, 0.0), (-math.pi / 2, 0.0, 0.0)),
    "joint_3": ("revolute", "link2", "link3", (A2, 0.0, D3), (0.0, 0.0, 0.0)),
    "wrist_centre": ("fixed", "link3", "wrist", (A3, -D4, 0.0), (math.pi / 2, 0.0, 0.0)),
}
#: Joint limits [deg] of the PUMA 560 in these frames (joints 1 to 3): Unimation's ranges
#: -160..160, -225..45 and -45..225 degrees. The paper's trajectory leaves joint 3's
#: (x_d,3 = cos wt - 1 spans -2..0 rad); the simulated plant, as the paper's model, has no
#: stops, so the limits are the URDF's statement of the real arm, not enforced.
JOINT_LIMITS = ((-160.0, 160.0), (-225.0, 45.0), (-45.0, 225.0))
#: PUMA 560 maximum joint torques, joints 1-3 [N m]: Armstrong, Khatib & Burdick, ICRA 1986,
#: Table 7 "Maximum Torque" (97.6, 186.4, 89.4, 24.2, 20.1, 21.3 N m for joints 1-6), as quoted
#: in secondary sources (the primary table was not legible here). The URDF's effort limits, and
#: the laws' and the injector's saturation where it is on.
TORQUE_LIMITS_NM = (97.6, 186.4, 89.4)
#: Standard gravity [m/s^2] behind the model's gravity constants g1..g5.
GRAVITY = 9.81
#: Named joint poses [rad]: "L", q = 0 (upper arm along +x0, forearm up).
POSES = {"L": (0.0, 0.0, 0.0)}
