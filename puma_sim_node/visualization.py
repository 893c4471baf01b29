"""The arm for a 3D viewer, without rclpy: forward kinematics, a URDF robot description, and
``visualization_msgs/MarkerArray`` messages encoded as CDR.

Kinematics: Armstrong, Khatib & Burdick's frames (Craig's modified DH), as in
``shared/reference/puma560_3dof.md``: a2 = 0.4318 m, d2 + d3 = 0.2435 - 0.0934 = 0.1501 m
(shoulder offset towards +y0), a3 = -0.0203 m, d4 = 0.4331 m; q = 0 is the "L" pose (upper arm
along +x0, forearm up). The base frame of the dynamics is at the shoulder; the viewer's
``world`` frame is the floor under the pedestal, :data:`PEDESTAL_M` below it (visual only: the
pedestal height changes nothing in M, C or G).

Markers (frame ``world``, stamped with simulation time): the arm as a line strip base ->
shoulder -> shoulder offset -> elbow -> forearm -> wrist centre plus spheres at the joints
(namespace ``arm``), and the reference pose x_d as a translucent ghost (namespace
``reference``). No tf2 is needed to view them (the wheels have no tf2_msgs).
"""
from __future__ import annotations

import math
import struct
from collections.abc import Sequence

import numpy as np

#: Modified-DH lengths [m] (AKB).
A2, D2, D3, A3, D4 = 0.4318, 0.2435, -0.0934, -0.0203, 0.4331
#: Height of the shoulder above the floor [m] (visual only).
PEDESTAL_M = 0.6604

_ENCAPSULATION = b"\x00\x01\x00\x00"
#: visualization_msgs/Marker types used here
LINE_STRIP, SPHERE_LIST, CYLINDER = 4, 7, 3


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _t(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def forward_kinematics(q: Sequence[float]) -> np.ndarray:
    """(6, 3) points [m] in ``world`` for joint angles ``q`` [rad]: floor under the base,
    shoulder (joints 1 and 2), shoulder offset end, elbow (joint 3), the forearm's start
    (a3 behind the elbow axis) and the wrist centre."""
    q1, q2, q3 = (float(x) for x in q)
    base = _t(0.0, 0.0, PEDESTAL_M) @ _rz(q1)
    f2 = base @ _rx(-math.pi / 2) @ _t(0.0, 0.0, D2) @ _rz(q2)
    f3 = f2 @ _t(A2, 0.0, 0.0) @ _t(0.0, 0.0, D3) @ _rz(q3)
    f3b = f3 @ _rx(math.pi / 2) @ _t(A3, 0.0, 0.0)
    wrist = f3b @ _t(0.0, 0.0, D4)
    return np.array([[0.0, 0.0, 0.0], base[:3, 3], f2[:3, 3], f3[:3, 3], f3b[:3, 3],
                     wrist[:3, 3]])


def urdf() -> str:
    """A URDF of the 3-DOF arm in the same frames (joint origins from the modified DH
    transforms), for RViz / robot_state_publisher users; simple cylinders as visuals."""
    def cyl(length: float, xyz: str, rpy: str, color: str) -> str:
        return (f'<visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry><cylinder radius="0.04" '
                f'length="{abs(length):.4f}"/></geometry><material name="{color}"/></visual>')
    h = PEDESTAL_M
    return f"""<?xml version="1.0"?>
<robot name="puma560_3dof">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="orange"><color rgba="1.0 0.55 0.1 1"/></material>
  <link name="world"/>
  <link name="base_link">{cyl(h, f"0 0 {h / 2:.4f}", "0 0 0", "grey")}</link>
  <joint name="world_base" type="fixed"><parent link="world"/><child link="base_link"/></joint>
  <link name="link1"/>
  <joint name="joint_1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 {h:.4f}" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.79" upper="2.79" effort="97.6" velocity="5"/></joint>
  <link name="link2">{cyl(A2, f"{A2 / 2:.4f} 0 0", "0 1.5708 0", "orange")}</link>
  <joint name="joint_2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 {D2:.4f} 0" rpy="-1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.93" upper="0.79" effort="186.4" velocity="5"/></joint>
  <link name="link3">{cyl(D4, f"{A3:.4f} {-D4 / 2:.4f} 0", "1.5708 0 0", "orange")}</link>
  <joint name="joint_3" type="revolute"><parent link="link2"/><child link="link3"/>
    <origin xyz="{A2:.4f} 0 {D3:.4f}" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.79" upper="3.93" effort="89.4" velocity="5"/></joint>
  <link name="wrist"/>
  <joint name="wrist_centre" type="fixed"><parent link="link3"/><child link="wrist"/>
    <origin xyz="{A3:.4f} {-D4:.4f} 0" rpy="1.5708 0 0"/></joint>
</robot>
"""


class _Cdr:
    """Little-endian CDR (XCDR1, as rclpy writes it): alignment counted after the 4-byte
    encapsulation header."""

    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION)

    def _align(self, n: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - 4) % n)

    def put(self, fmt: str, *values) -> None:
        self._align(struct.calcsize(fmt[0]))
        self.buf += struct.pack("<" + fmt, *values)

    def string(self, s: str) -> None:
        data = s.encode() + b"\x00"
        self.put("I", len(data))
        self.buf += data

    def seq_header(self, n: int) -> None:
        self.put("I", n)


def _marker(w: _Cdr, t_ns: int, ns: str, mid: int, kind: int, points: np.ndarray,
            scale: tuple, rgba: tuple) -> None:
    w.put("iI", t_ns // 1_000_000_000, t_ns % 1_000_000_000)      # header.stamp
    w.string("world")                                             # header.frame_id
    w.string(ns)
    w.put("iii", mid, kind, 0)                                    # id, type, action ADD
    w.put("ddddddd", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)           # pose (identity)
    w.put("ddd", *scale)
    w.put("ffff", *rgba)
    w.put("iI", 0, 0)                                             # lifetime: forever
    w.put("B", 0)                                                 # frame_locked
    w.seq_header(len(points))
    for p in points:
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


def arm_markers(t_ns: int, q: Sequence[float], ns: str = "arm",
                rgba: tuple = (1.0, 0.55, 0.1, 1.0)) -> bytes:
    """CDR of a MarkerArray: the arm at ``q`` [rad] as a line strip and joint spheres of colour
    ``rgba`` (and, for ``ns`` = "arm", the pedestal), namespace ``ns``, stamped ``t_ns`` [ns] in
    frame ``world``."""
    pts = forward_kinematics(q)
    w = _Cdr()
    markers = [(0, LINE_STRIP, pts[1:], (0.06, 0.0, 0.0), rgba),
               (1, SPHERE_LIST, pts[[1, 3, 5]], (0.1, 0.1, 0.1), rgba)]
    if ns == "arm":
        markers.append((2, LINE_STRIP, pts[:2], (0.18, 0.0, 0.0), (0.4, 0.4, 0.4, 1.0)))
    w.seq_header(len(markers))
    for mid, kind, p, scale, color in markers:
        _marker(w, t_ns, ns, mid, kind, p, scale, color)
    return bytes(w.buf)


def reference_markers(t_ns: int, x_d: Sequence[float]) -> bytes:
    """CDR of the MarkerArray of the reference pose ``x_d`` [rad] at ``t_ns`` [ns]: a
    translucent ghost arm."""
    return arm_markers(t_ns, x_d, ns="reference", rgba=(0.2, 0.6, 1.0, 0.35))


def marker_array_stamp_ns(cdr: bytes) -> int:
    """The stamp [ns] of ``cdr``, a MarkerArray from :func:`arm_markers` (its first marker's)."""
    sec, nsec = struct.unpack_from("<iI", cdr, 8)
    return sec * 1_000_000_000 + nsec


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
