"""The arm in 3D: forward kinematics in the model's frames, the URDF, the MarkerArray encoding,
and the markers a recording carries."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import MarkerArray

from graph_common import conventions as rc
from graph_common.formats import cdr as cdr_format
from puma_sim_node import visualization as viz

RNG = np.random.default_rng(14)
RANDOM_Q = [tuple(RNG.uniform(-3.0, 3.0, 3)) for _ in range(50)]


def test_the_poses_of_the_reference_conventions():
    """q = 0: upper arm along +x0, forearm up, wrist 20.3 mm behind the elbow axis, shoulder
    offset 0.1501 m along +y0; q = (0, 0, pi/2) stretched horizontally; (0, -pi/2, pi/2) up."""
    H = viz.PEDESTAL_M
    p = viz.forward_kinematics((0.0, 0.0, 0.0))
    np.testing.assert_allclose(p[3], (0.4318, 0.1501, H), atol=1e-12)
    np.testing.assert_allclose(p[5], (0.4318 - 0.0203, 0.1501, H + 0.4331), atol=1e-12)
    p = viz.forward_kinematics((0.0, 0.0, math.pi / 2))
    np.testing.assert_allclose(p[5], (0.4318 + 0.4331, 0.1501, H + 0.0203), atol=1e-12)
    p = viz.forward_kinematics((0.0, -math.pi / 2, math.pi / 2))
    np.testing.assert_allclose(p[5], (-0.0203, 0.1501, H + 0.4318 + 0.4331), atol=1e-12)


@pytest.mark.parametrize("q", RANDOM_Q[:10])
def test_links_are_rigid_and_joint_1_turns_about_the_vertical(q):
    p = viz.forward_kinematics(q)
    lengths = np.linalg.norm(np.diff(p, axis=0), axis=1)
    np.testing.assert_allclose(lengths, (viz.PEDESTAL_M, viz.D2, math.hypot(viz.A2, viz.D3),
                                         abs(viz.A3), viz.D4), atol=1e-12)
    turned = viz.forward_kinematics((q[0] + 0.7, q[1], q[2]))
    np.testing.assert_allclose(turned[:, 2], p[:, 2], atol=1e-12)          # heights unchanged
    np.testing.assert_allclose(np.hypot(turned[:, 0], turned[:, 1]),
                               np.hypot(p[:, 0], p[:, 1]), atol=1e-12)


def test_the_signs_of_the_joints_match_the_model():
    """+q2 lowers the upper arm; +q3 tilts the forearm forward (reference conventions)."""
    p0 = viz.forward_kinematics((0.0, 0.0, 0.0))
    assert viz.forward_kinematics((0.0, 0.1, 0.0))[3, 2] < p0[3, 2]
    assert viz.forward_kinematics((0.0, 0.0, 0.1))[5, 0] > p0[5, 0]


def test_the_urdf_has_the_same_kinematics():
    robot = ET.fromstring(viz.urdf())
    joints = {j.get("name"): j for j in robot.iter("joint")}
    revolute = [n for n, j in joints.items() if j.get("type") == "revolute"]
    assert revolute == ["joint_1", "joint_2", "joint_3"] == list(rc.JOINT_NAMES)
    xyz = {n: tuple(float(v) for v in joints[n].find("origin").get("xyz").split())
           for n in revolute}
    assert xyz["joint_1"] == (0.0, 0.0, viz.PEDESTAL_M)
    assert xyz["joint_2"] == (0.0, viz.D2, 0.0) and xyz["joint_3"] == (viz.A2, 0.0, viz.D3)


@pytest.mark.parametrize("q", RANDOM_Q[:5])
def test_markers_decode_with_rclpy_to_the_forward_kinematics(q):
    t_ns = 12_340_000_000
    for cdr, ns in ((viz.arm_markers(t_ns, q), "arm"), (viz.reference_markers(t_ns, q),
                                                        "reference")):
        msg = deserialize_message(cdr, MarkerArray)
        assert cdr_format.marker_array_stamp_ns(cdr) == t_ns
        strip = msg.markers[0]
        assert strip.header.frame_id == "world" and strip.ns == ns and strip.type == viz.LINE_STRIP
        assert strip.header.stamp.sec == 12 and strip.header.stamp.nanosec == 340_000_000
        pts = np.array([(p.x, p.y, p.z) for p in strip.points])
        np.testing.assert_array_equal(pts, viz.forward_kinematics(q)[1:])
        # rclpy's own bytes decode to the same message (ours differ only in padding)
        assert deserialize_message(serialize_message(msg), MarkerArray) == msg


def test_markers_are_due_every_20_ms_of_simulation_time_whatever_the_rate():
    for h_ns in (200_000, 333_333, 1_000_000, 30_000_000):
        t = np.arange(0, 2_000_000_000, h_ns, dtype=np.int64)
        idx = viz.marker_samples(t)
        prev = [None] + list(t[:-1])
        assert list(idx) == [k for k in range(len(t)) if viz.marker_due(int(t[k]), prev[k])]
        slots = t[idx] // viz.MARKER_PERIOD_NS
        assert idx[0] == 0 and len(set(slots)) == len(slots)


def test_a_recording_carries_the_description_and_markers_that_match_the_joint_states(tmp_path):
    """A 3 s scenario 2 recording read with Foxglove's own MCAP libraries: one robot
    description, a marker message every 20 ms of sim time, each at the FK of /joint_states."""
    from scenarios.backends.inprocess import record
    from scenarios.config import find_scenario, load_scenario, resolve
    r = resolve(load_scenario(find_scenario("fault")), controllers=["ppc"], duration_s=3.0,
                output_dir=str(tmp_path))
    record(r, "ppc", tmp_path / "ppc.mcap", block_samples=4096)
    q, arm, ghost, urdf, tf, tf_static = {}, {}, {}, [], {}, []
    with open(tmp_path / "ppc.mcap", "rb") as f:
        for _, ch, m, msg in make_reader(f, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages(topics=[rc.TOPIC_JOINT_STATES, rc.TOPIC_ARM_MARKERS,
                                               rc.TOPIC_REFERENCE_MARKERS,
                                               rc.TOPIC_ROBOT_DESCRIPTION, rc.TOPIC_TF,
                                               rc.TOPIC_TF_STATIC]):
            if ch.topic == rc.TOPIC_JOINT_STATES:
                q[m.log_time] = tuple(msg.position)
            elif ch.topic == rc.TOPIC_ROBOT_DESCRIPTION:
                urdf.append(msg.data)
            elif ch.topic == rc.TOPIC_TF:
                tf[m.log_time] = msg
            elif ch.topic == rc.TOPIC_TF_STATIC:
                tf_static.append(msg)
            else:
                (arm if ch.topic == rc.TOPIC_ARM_MARKERS else ghost)[m.log_time] = msg
    assert urdf == [viz.urdf()]
    assert len(arm) == len(ghost) == 150 and sorted(arm) == sorted(ghost)
    assert sorted(arm) == [k * viz.MARKER_PERIOD_NS for k in range(150)]
    for t, msg in arm.items():
        pts = np.array([(p.x, p.y, p.z) for p in msg.markers[0].points])
        np.testing.assert_array_equal(pts, viz.forward_kinematics(q[t])[1:])
    # /tf: every revolute joint at each marker stamp, chained from world through /tf_static
    assert sorted(tf) == sorted(arm) and len(tf_static) == 1
    for t, msg in tf.items():
        assert [(x.header.frame_id, x.child_frame_id) for x in msg.transforms] == [
            ("base_link", "link1"), ("link1", "link2"), ("link2", "link3")]
        assert all(x.header.stamp.sec * 10**9 + x.header.stamp.nanosec == t
                   for x in msg.transforms)
        poses = chain(tf_static[0].transforms + msg.transforms)
        fk = viz.forward_kinematics(q[t])
        for frame, point in (("link1", 1), ("link2", 2), ("link3", 3), ("wrist", 5)):
            np.testing.assert_allclose(poses[frame][:3, 3], fk[point], atol=1e-12)


def _matrix(tr) -> np.ndarray:
    x, y, z, w = (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w)
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = (tr.translation.x, tr.translation.y, tr.translation.z)
    return m


def chain(transforms) -> dict[str, np.ndarray]:
    """Each frame's pose in ``world`` from decoded TransformStamped messages (a tf tree)."""
    parent = {x.child_frame_id: (x.header.frame_id, _matrix(x.transform)) for x in transforms}
    poses = {"world": np.eye(4)}

    def pose(frame: str) -> np.ndarray:
        if frame not in poses:
            up, m = parent[frame]
            poses[frame] = pose(up) @ m
        return poses[frame]
    for frame in parent:
        pose(frame)
    return poses


@pytest.mark.parametrize("q", RANDOM_Q[:5])
def test_tf_is_what_pinocchio_places_each_link_of_the_urdf_at(q):
    """The transforms of one /tf message, chained, put every link where Pinocchio's forward
    kinematics of the URDF does (robot_state_publisher's semantics: parent -> child per joint)."""
    pin = pytest.importorskip("pinocchio")
    from mcap.records import Schema
    from graph_common.formats.msg_definitions import message_definition
    name = "tf2_msgs/msg/TFMessage"
    decode = DecoderFactory().decoder_for("cdr", Schema(
        id=1, name=name, encoding="ros2msg", data=message_definition(name).encode()))
    poses = chain(decode(viz.tf_static()).transforms
                  + decode(viz.tf_message(123_456_789, q)).transforms)
    m = pin.buildModelFromXML(viz.urdf())
    d = m.createData()
    pin.framesForwardKinematics(m, d, np.asarray(q, dtype=float))
    for frame in ("base_link", "link1", "link2", "link3", "wrist"):
        placement = d.oMf[m.getFrameId(frame)]
        np.testing.assert_allclose(poses[frame][:3, :3], placement.rotation, atol=1e-12)
        np.testing.assert_allclose(poses[frame][:3, 3], placement.translation, atol=1e-12)


def test_the_shipped_foxglove_layout_plots_what_its_titles_say():
    """Every plot path of scenarios/foxglove_layout.json is a recorded topic, and each
    diagnostics path is a field of the diagnostics message that its label names (the bound,
    the scenario's, present for every law)."""
    import json
    import re
    from pathlib import Path

    from graph_common.formats.cdr import DIAGNOSTICS_FIELDS
    from scenarios.recording.mcap_io import PROJECT_TOPICS
    layout = json.loads((Path(__file__).resolve().parents[1] / "scenarios"
                         / "foxglove_layout.json").read_text())
    panels = layout["configById"]
    assert set(panels["3D!arm"]["topics"]) == {rc.TOPIC_ARM_MARKERS, rc.TOPIC_REFERENCE_MARKERS}
    # the robot model: the URDF of the recorded /robot_description, posed by the recorded /tf
    (urdf,) = [v for v in panels["3D!arm"]["layers"].values() if v["layerId"] == "foxglove.Urdf"]
    assert (urdf["sourceType"], urdf["topic"]) == ("topic", rc.TOPIC_ROBOT_DESCRIPTION)
    assert urdf.get("controlMode", "tf") == "tf" and panels["3D!arm"]["followTf"] == "world"
    names = {"‖e1‖": "norm_e1", "γ1 (the scenario's bound)": "bound_gamma1",
             "Φ (1 from Ts on)": "phi", "κ̂": "kappa_hat", "ξ": "xi", "N(ξ)": "n_xi"}
    seen = 0
    for key, panel in panels.items():
        for p in panel.get("paths", []):
            topic, field, index = re.fullmatch(r"(/[\w/]+)\.(\w+)(?:\[(\d+)\])?",
                                               p["value"]).groups()
            assert topic in PROJECT_TOPICS, p
            if topic == rc.TOPIC_CONTROLLER_DIAGNOSTICS:
                assert index is None and field in DIAGNOSTICS_FIELDS, p
                assert field == names[p["label"]], p
            else:
                assert field == "effort" and int(index) == int(p["label"][-1]) - 1, p
            seen += 1
    assert seen == 12
    leaves = re.findall(r'"((?:3D|Plot)![\w]+)"', json.dumps(layout["layout"]))
    assert sorted(leaves) == sorted(panels)
    # Foxglove reads a panel's own title from foxglovePanelTitle; the error (~1e-4 rad) has an
    # axis of its own, not one shared with Phi (0..1) and gamma1 (0.1)
    plots = {k: v for k, v in panels.items() if k.startswith("Plot!")}
    assert all("foxglovePanelTitle" in v and "title" not in v for v in plots.values())
    assert [p["label"] for p in panels["Plot!e1"]["paths"]] == ["‖e1‖"]
    assert [p["label"] for p in panels["Plot!phi"]["paths"]] == ["Φ (1 from Ts on)",
                                                                 "γ1 (the scenario's bound)"]
