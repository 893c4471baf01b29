"""The arm for a 3D viewer, without rclpy: forward kinematics, a URDF robot description, and
``visualization_msgs/MarkerArray`` messages encoded as CDR.

Kinematics, frames, joints and limits are the robot's one description
(:mod:`puma_sim_node.robot`); q = 0 is the "L" pose (upper arm along +x0, forearm up).

Markers (frame ``world``, stamped with simulation time): the arm as a line strip base ->
shoulder -> shoulder offset -> elbow -> forearm -> wrist centre plus spheres at the joints
(namespace ``arm``), and the reference pose x_d as a translucent ghost (namespace
``reference``). /tf and /tf_static as robot_state_publisher would publish them for the URDF
(:func:`tf_block`, :func:`tf_static`), encoded here as well: the one encoding of them, which
the plant publishes on DDS and every recording and the live view carry.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from graph_common.compiling import jit
from graph_common.formats.cdr import CdrWriter, stamped_rows
from puma_sim_node.robot import (A2, A3, D2, D3, D4, JOINT_LIMITS, JOINTS, PEDESTAL_M,
                                  PEDESTAL_MASS, PEDESTAL_RADIUS, TORQUE_LIMITS_NM)
from puma_sim_node.inertials import Inertial, link_inertials


#: visualization_msgs/Marker types used here
LINE_STRIP, SPHERE_LIST, CYLINDER = 4, 7, 3


@jit
def _fk(q1: float, q2: float, q3: float) -> tuple:
    """The 6 points of :func:`forward_kinematics` as 18 floats (x, y, z each): the modified-DH
    chain T(0, 0, h) Rz(q1) Rx(-pi/2) T(0, 0, d2) Rz(q2) T(a2, 0, d3) Rz(q3) Rx(pi/2)
    T(a3, 0, 0) T(0, 0, d4) multiplied out (frame axes as columns)."""
    c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    c3, s3 = math.cos(q3), math.sin(q3)
    h = PEDESTAL_M
    x2 = (c2 * c1, c2 * s1, -s2)                 # frame 2: x2, y2, z2 = (-s1, c1, 0)
    y2 = (-s2 * c1, -s2 * s1, -c2)
    p2 = (-s1 * D2, c1 * D2, h)
    p3 = (p2[0] + A2 * x2[0] - D3 * s1, p2[1] + A2 * x2[1] + D3 * c1, p2[2] + A2 * x2[2])
    x3 = (c3 * x2[0] + s3 * y2[0], c3 * x2[1] + s3 * y2[1], c3 * x2[2] + s3 * y2[2])
    y3 = (-s3 * x2[0] + c3 * y2[0], -s3 * x2[1] + c3 * y2[1], -s3 * x2[2] + c3 * y2[2])
    p3b = (p3[0] + A3 * x3[0], p3[1] + A3 * x3[1], p3[2] + A3 * x3[2])
    pw = (p3b[0] - D4 * y3[0], p3b[1] - D4 * y3[1], p3b[2] - D4 * y3[2])
    return (0.0, 0.0, 0.0, 0.0, 0.0, h, p2[0], p2[1], p2[2], p3[0], p3[1], p3[2],
            p3b[0], p3b[1], p3b[2], pw[0], pw[1], pw[2])


def forward_kinematics(q: Sequence[float]) -> np.ndarray:
    """(6, 3) points [m] in ``world`` for joint angles ``q`` [rad]: floor under the base,
    shoulder (joints 1 and 2), shoulder offset end, elbow (joint 3), the forearm's start
    (a3 behind the elbow axis) and the wrist centre."""
    return np.array(_fk(float(q[0]), float(q[1]), float(q[2]))).reshape(6, 3)


def inertial_xml(i) -> str:
    """The URDF ``<inertial>`` element of ``i``, an :class:`puma_sim_node.inertials.Inertial`,
    to full double precision."""
    xx, xy, xz, yy, yz, zz = (repr(float(v)) for v in i.inertia)
    x, y, z = (repr(float(v)) for v in i.com)
    return (f'<inertial><origin xyz="{x} {y} {z}" rpy="0 0 0"/><mass value="{i.mass!r}"/>'
            f'<inertia ixx="{xx}" ixy="{xy}" ixz="{xz}" iyy="{yy}" iyz="{yz}" izz="{zz}"/>'
            f'</inertial>')


@functools.cache
def urdf() -> str:
    """A URDF of the 3-DOF arm in the same frames (joint origins from the modified DH
    transforms), with the links' inertials of the simulated robot
    (:func:`puma_sim_node.inertials.link_inertials`, nominal constants; the rotor inertias are
    armature, which a URDF cannot hold), the PUMA 560's joint limits (:data:`JOINT_LIMITS`)
    and torque limits, and simple cylinders as visuals. Numbers are written to full double
    precision."""
    tau_max = TORQUE_LIMITS_NM
    inertials = link_inertials()
    h = PEDESTAL_M
    ip = PEDESTAL_MASS * (3 * PEDESTAL_RADIUS ** 2 + h * h) / 12
    inertials["base_link"] = Inertial(PEDESTAL_MASS, (0.0, 0.0, h / 2),
                                      (ip, 0.0, 0.0, ip, 0.0, PEDESTAL_MASS * PEDESTAL_RADIUS ** 2 / 2))
    lim = [(math.radians(lo), math.radians(hi)) for lo, hi in JOINT_LIMITS]

    def cyl(length: float, xyz: str, rpy: str, color: str) -> str:
        return (f'<visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry><cylinder radius="0.04" '
                f'length="{abs(length):.4f}"/></geometry><material name="{color}"/></visual>')

    def joint(name: str) -> str:
        kind, parent, child, xyz, rpy = JOINTS[name]
        head = (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
                f'<child link="{child}"/>\n    <origin xyz="{" ".join(map(repr, xyz))}" '
                f'rpy="{" ".join(map(repr, rpy))}"/>')
        if kind == "fixed":
            return head + "</joint>"
        n = int(name[-1])
        return (head + f'<axis xyz="0 0 1"/><limit lower="{lim[n - 1][0]!r}" '
                f'upper="{lim[n - 1][1]!r}" effort="{tau_max[n - 1]!r}" velocity="5"/></joint>')
    return f"""<?xml version="1.0"?>
<robot name="puma560_3dof">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="orange"><color rgba="1.0 0.55 0.1 1"/></material>
  <link name="world"/>
  <link name="base_link">{cyl(h, f"0 0 {h / 2:.4f}", "0 0 0", "grey")}
    {inertial_xml(inertials["base_link"])}</link>
  {joint("world_base")}
  <link name="link1">{inertial_xml(inertials["link1"])}</link>
  {joint("joint_1")}
  <link name="link2">{cyl(A2, f"{A2 / 2:.4f} 0 0", "0 1.5708 0", "orange")}
    {inertial_xml(inertials["link2"])}</link>
  {joint("joint_2")}
  <link name="link3">{cyl(D4, f"{A3:.4f} {-D4 / 2:.4f} 0", "1.5708 0 0", "orange")}
    {inertial_xml(inertials["link3"])}</link>
  {joint("joint_3")}
  <link name="wrist">{inertial_xml(inertials["wrist"])}</link>
  {joint("wrist_centre")}
</robot>
"""


def _marker(w: CdrWriter, t_ns: int, ns: str, mid: int, kind: int, points: np.ndarray,
            scale: tuple, rgba: tuple) -> tuple[int, int]:
    """Append one Marker; returns the offsets of its stamp and of its first point."""
    stamp = w.put("iI", t_ns // 1_000_000_000, t_ns % 1_000_000_000)      # header.stamp
    w.string("world")                                             # header.frame_id
    w.string(ns)
    w.put("iii", mid, kind, 0)                                    # id, type, action ADD
    w.put("ddddddd", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)           # pose (identity)
    w.put("ddd", *scale)
    w.put("ffff", *rgba)
    w.put("iI", 0, 0)                                             # lifetime: forever
    w.put("B", 0)                                                 # frame_locked
    w.seq_header(len(points))
    first = w.put("ddd", *points[0])
    for p in points[1:]:
        w.put("ddd", *p)
    w.seq_header(0)                                               # colors
    w.string("")                                                  # texture_resource
    w.put("iI", 0, 0)                                             # texture.header.stamp
    w.string("")                                                  # texture.header.frame_id
    w.string("")                                                  # texture.format
    w.seq_header(0)                                               # texture.data
    w.seq_header(0)                                               # uv_coordinates
    w.string("")                                                  # text
    w.string("")                                                  # mesh_resource
    w.string("")                                                  # mesh_file.filename
    w.seq_header(0)                                               # mesh_file.data
    w.put("B", 0)                                                 # mesh_use_embedded_materials
    return stamp, first


#: the points of :func:`forward_kinematics` each marker draws, in order
_MARKER_POINTS = {0: [1, 2, 3, 4, 5], 1: [1, 3, 5], 2: [0, 1]}


@functools.lru_cache(maxsize=None)
def _layout(ns: str, rgba: tuple) -> tuple[bytes, tuple[int, ...], np.ndarray]:
    """A MarkerArray of namespace ``ns`` encoded once (at t = 0, q = 0), the offsets of its
    markers' stamps, and the (offset, FK point) of every point it carries: every message of
    that namespace is this template with those fields set (the layout does not change)."""
    pts = forward_kinematics((0.0, 0.0, 0.0))
    w = CdrWriter()
    markers = [(0, LINE_STRIP, (0.06, 0.0, 0.0), rgba),
               (1, SPHERE_LIST, (0.1, 0.1, 0.1), rgba)]
    if ns == "arm":
        markers.append((2, LINE_STRIP, (0.18, 0.0, 0.0), (0.4, 0.4, 0.4, 1.0)))
    w.seq_header(len(markers))
    stamps, points = [], []
    for mid, kind, scale, color in markers:
        which = _MARKER_POINTS[mid]
        stamp, first = _marker(w, 0, ns, mid, kind, pts[which], scale, color)
        stamps.append(stamp)
        points += [(first + 24 * i, p) for i, p in enumerate(which)]
    return bytes(w.buf), tuple(stamps), np.array(points)


def arm_markers(t_ns: int, q: Sequence[float], ns: str = "arm",
                rgba: tuple = (1.0, 0.55, 0.1, 1.0)) -> bytes:
    """CDR of a MarkerArray: the arm at ``q`` [rad] as a line strip and joint spheres of colour
    ``rgba`` (and, for ``ns`` = "arm", the pedestal), namespace ``ns``, stamped ``t_ns`` [ns] in
    frame ``world``."""
    return bytes(arm_markers_block(np.array([t_ns]), np.array([q], dtype=float), ns, rgba)[0])


def arm_markers_block(t_ns: np.ndarray, q: np.ndarray, ns: str = "arm",
                      rgba: tuple = (1.0, 0.55, 0.1, 1.0)) -> np.ndarray:
    """:func:`arm_markers` of many samples at once (namespace ``ns``, colour ``rgba``): (M,
    size) uint8, row k the message of stamp t_ns[k] and joint angles q[k] (M, 3)."""
    template, stamps, points = _layout(ns, tuple(rgba))
    rows = stamped_rows(template, stamps, t_ns)
    fk = np.array([_fk(float(a), float(b), float(c)) for a, b, c in q]).reshape(-1, 6, 3)
    for at, p in points:
        rows[:, at:at + 24] = np.ascontiguousarray(fk[:, p, :], dtype="<f8").view(np.uint8)
    return rows


#: the colour of the reference's ghost arm
REFERENCE_RGBA = (0.2, 0.6, 1.0, 0.35)


def reference_markers(t_ns: int, x_d: Sequence[float]) -> bytes:
    """CDR of the MarkerArray of the reference pose ``x_d`` [rad] at ``t_ns`` [ns]: a
    translucent ghost arm."""
    return bytes(reference_markers_block(np.array([t_ns]), np.array([x_d], dtype=float))[0])


def reference_markers_block(t_ns: np.ndarray, x_d: np.ndarray) -> np.ndarray:
    """:func:`reference_markers` of many samples at once: row k for stamp t_ns[k] and x_d[k]."""
    return arm_markers_block(t_ns, x_d, ns="reference", rgba=REFERENCE_RGBA)


#: Marker messages are published on the first sample at or after each multiple of this [ns]
#: of simulation time (50 Hz: what a viewer needs; a fraction of the 5 kHz samples).
MARKER_PERIOD_NS = 20_000_000


def marker_due(t_ns: int, previous_ns: int | None) -> bool:
    """Whether the sample at ``t_ns`` [ns] carries markers, given ``previous_ns``, the previous
    sample's stamp (None for the first sample, which always does)."""
    return previous_ns is None or t_ns // MARKER_PERIOD_NS != previous_ns // MARKER_PERIOD_NS


def marker_samples(t_ns: np.ndarray) -> np.ndarray:
    """Indices of the samples of stamps ``t_ns`` (consecutive samples of one run, the first
    being the run's first) that carry markers, by :func:`marker_due`."""
    t = np.asarray(t_ns, dtype=np.int64)
    slot = t // MARKER_PERIOD_NS
    return np.flatnonzero(np.concatenate([[True], slot[1:] != slot[:-1]]))


# ----------------------------------------------------------------------------- /tf

#: The joints whose transforms go on /tf (the revolute ones, in joint order) and on
#: /tf_static (the fixed ones), as robot_state_publisher splits them.
TF_JOINTS = ("joint_1", "joint_2", "joint_3")
TF_STATIC_JOINTS = ("world_base", "wrist_centre")


def quaternion_of_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the URDF rotation Rz(yaw) Ry(pitch) Rx(roll) (fixed axes x, y, z)."""
    # scipy imported here: only the /tf templates, made once, need it (the nodes' start-up)
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_euler("xyz", (roll, pitch, yaw)).as_quat()
    return float(x), float(y), float(z), float(w)


@functools.cache
def _tf_layout(joints: tuple[str, ...]) -> tuple[bytes, tuple[int, ...], tuple[int, ...]]:
    """A tf2_msgs/TFMessage of ``joints``' transforms (parent -> child, at angle 0, stamp 0)
    encoded once, with the offsets of each transform's stamp and rotation: every message is
    this template with those fields set (frame names, hence the layout, never change)."""
    w = CdrWriter()
    w.seq_header(len(joints))
    stamps, rotations = [], []
    for name in joints:
        _, parent, child, xyz, rpy = JOINTS[name]
        stamps.append(w.put("iI", 0, 0))                              # header.stamp
        w.string(parent)                                              # header.frame_id
        w.string(child)                                               # child_frame_id
        w.put("ddd", *xyz)                                            # translation
        rotations.append(w.put("dddd", *quaternion_of_rpy(*rpy)))     # rotation
    return bytes(w.buf), tuple(stamps), tuple(rotations)


@functools.cache
def _origin_rotations(joints: tuple[str, ...]) -> tuple[tuple[float, float, float, float], ...]:
    """(x, y, z, w) of each of ``joints``' origin rotations (:func:`quaternion_of_rpy`)."""
    return tuple(quaternion_of_rpy(*JOINTS[name][4]) for name in joints)


def tf_block(t_ns: np.ndarray, q: np.ndarray) -> np.ndarray:
    """CDR of the /tf messages of many samples: (M, size) uint8, row k the TFMessage of the
    revolute joints' transforms (:data:`TF_JOINTS`, parent link -> child link, as
    robot_state_publisher publishes them) at joint angles q[k] (M, 3) [rad], each stamped
    t_ns[k] [ns]. A joint's rotation is its origin's rotation times Rz(q_i)."""
    template, stamps, rotations = _tf_layout(TF_JOINTS)
    rows = stamped_rows(template, stamps, t_ns)
    q = np.asarray(q, dtype=float).reshape(len(rows), 3)
    for i, (rot, (x, y, z, w)) in enumerate(zip(rotations, _origin_rotations(TF_JOINTS))):
        s, c = np.sin(q[:, i] / 2), np.cos(q[:, i] / 2)       # (x, y, z, w) * (0, 0, s, c)
        quat = np.stack([x * c + y * s, y * c - x * s, z * c + w * s, w * c - z * s], axis=1)
        rows[:, rot:rot + 32] = np.ascontiguousarray(quat, dtype="<f8").view(np.uint8)
    return rows


def tf_message(t_ns: int, q: Sequence[float]) -> bytes:
    """CDR of one /tf message (:func:`tf_block`) at joint angles ``q`` [rad], stamp ``t_ns``."""
    return bytes(tf_block(np.array([t_ns]), np.array([q], dtype=float))[0])


def tf_static() -> bytes:
    """CDR of the /tf_static message: the fixed joints' transforms (:data:`TF_STATIC_JOINTS`),
    stamped 0."""
    return _tf_layout(TF_STATIC_JOINTS)[0]
