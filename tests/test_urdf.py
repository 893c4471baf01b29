"""The URDF is the simulated robot: Pinocchio built from it (and from the recorded
/robot_description) has the model's M(q), C(q, qd) qd and G(q); its inertials are physical;
its joint limits are the PUMA 560's."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from puma_sim_node import inertials, model  # noqa: E402
from puma_sim_node import visualization as viz  # noqa: E402
from puma_sim_node.model import NOMINAL, PumaParams  # noqa: E402

RNG = np.random.default_rng(20261217)
STATES = [(RNG.uniform(-math.pi, math.pi, 3), RNG.uniform(-3.0, 3.0, 3)) for _ in range(100)]


def pinocchio_of(urdf: str):
    """Pinocchio's model of ``urdf`` with the rotor inertias as armature."""
    m = pin.buildModelFromXML(urdf)
    m.armature[:] = inertials.armature()
    return m, m.createData()


def dynamics_of(m, d, q, qd):
    """(M, C qd, G) of Pinocchio's model at (q, qd)."""
    M = pin.crba(m, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    G = pin.computeGeneralizedGravity(m, d, q).copy()
    return M, pin.rnea(m, d, q, qd, np.zeros(3)) - G, G


def assert_same_dynamics(urdf: str) -> None:
    m, d = pinocchio_of(urdf)
    assert [m.names[i] for i in range(1, m.njoints)] == ["joint_1", "joint_2", "joint_3"]
    for q, qd in STATES:
        M, Cqd, G = dynamics_of(m, d, q, qd)
        np.testing.assert_allclose(M, model.mass_matrix(q), rtol=1e-8, atol=0)
        Cm = model.coriolis(q, qd)
        np.testing.assert_allclose(Cqd, Cm, rtol=0, atol=1e-8 * np.abs(Cm).max())
        Gm = model.gravity(q) + inertials.gravity_residual(q)
        np.testing.assert_allclose(G, Gm, rtol=0, atol=1e-8 * np.abs(Gm).max())


def test_pinocchio_from_the_urdf_has_the_models_mass_matrix_coriolis_and_gravity():
    assert_same_dynamics(viz.urdf())


def test_without_the_armature_pinocchios_mass_matrix_misses_exactly_the_rotor_inertias():
    m = pin.buildModelFromXML(viz.urdf())
    d = m.createData()
    q = STATES[0][0]
    M = pin.crba(m, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    np.testing.assert_allclose(model.mass_matrix(q) - M, np.diag(inertials.armature()),
                               atol=1e-12)


def test_the_only_gravity_a_rigid_arm_cannot_have_is_the_constants_own_disagreement():
    """The residual is what the published constants disagree on (link 3's first moment from
    I5 + I16 and I12 against g2 + g5 and g4), small, and zero for constants that agree."""
    qs = [q for q, _ in STATES]
    worst = max(np.abs(inertials.gravity_residual(q)).max() for q in qs)
    assert 0.011 < worst < 0.0115                       # N m: 0.13 % of |G3|
    a2, g = inertials.A2, inertials.GRAVITY
    agreeing = NOMINAL._replace(g4=-g * NOMINAL.I12 / a2,
                                g5=-g * (NOMINAL.I5 + NOMINAL.I16) / a2 - NOMINAL.g2)
    assert max(np.abs(inertials.gravity_residual(q, agreeing)).max() for q in qs) < 1e-15
    m = pin.buildModelFromXML(urdf_of(agreeing))
    d = m.createData()
    for q in qs[:20]:
        np.testing.assert_allclose(pin.computeGeneralizedGravity(m, d, q),
                                   model.gravity(q, agreeing), rtol=0, atol=1e-12)


def urdf_of(p: PumaParams) -> str:
    """The URDF's text with the inertials of constants ``p`` instead of the nominal ones."""
    robot = ET.fromstring(viz.urdf())
    for name, inertial in inertials.link_inertials(p).items():
        link = robot.find(f"link[@name='{name}']")
        link.remove(link.find("inertial"))
        link.append(ET.fromstring(viz.inertial_xml(inertial)))
    return ET.tostring(robot, encoding="unicode")


def test_every_links_inertia_is_physical():
    """Positive mass, inertia about the centre of mass positive definite and meeting the
    triangle inequality (with a margin), for the nominal constants."""
    links = inertials.link_inertials()
    assert sorted(links) == ["link1", "link2", "link3", "wrist"]
    for name, i in links.items():
        e = np.linalg.eigvalsh(i.matrix())
        assert i.mass > 0 and e[0] > 0, (name, e)
        assert e[0] + e[1] >= e[2] * 1.02, (name, e)      # 2 % margin
    assert sum(i.mass for n, i in links.items() if n != "link1") == pytest.approx(
        inertials.M2 + inertials.M3)


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_the_derivation_holds_for_other_constants(sign):
    """The same derivation from the constants at one edge of their published tolerances."""
    assert_dynamics_of(PumaParams(*(v + sign * t for v, t in zip(NOMINAL, model.TOLERANCE))))


def assert_dynamics_of(p: PumaParams) -> None:
    m = pin.buildModelFromXML(urdf_of(p))
    m.armature[:] = (p.Im1, p.Im2, p.Im3)
    d = m.createData()
    for q, qd in STATES[:20]:
        M, Cqd, _ = dynamics_of(m, d, q, qd)
        np.testing.assert_allclose(M, model.mass_matrix(q, p), rtol=1e-8, atol=0)
        np.testing.assert_allclose(Cqd, model.coriolis(q, qd, p), rtol=0,
                                   atol=1e-8 * np.abs(model.coriolis(q, qd, p)).max())


def test_every_link_of_the_urdf_has_an_inertial_but_the_root():
    robot = ET.fromstring(viz.urdf())
    missing = [lk.get("name") for lk in robot.iter("link") if lk.find("inertial") is None]
    assert missing == ["world"]


def test_the_joint_limits_are_the_puma_560s_and_the_papers_trajectory_leaves_joint_3s():
    m = pin.buildModelFromXML(viz.urdf())
    lo, hi = np.degrees(m.lowerPositionLimit), np.degrees(m.upperPositionLimit)
    np.testing.assert_allclose(np.c_[lo, hi], viz.JOINT_LIMITS, atol=1e-9)
    np.testing.assert_allclose(m.effortLimit, model.PUMA560_TORQUE_LIMITS_NM)
    from ppc_controller_node.trajectory import SLOW
    x = np.array([SLOW(t)[0] for t in np.linspace(0.0, 2 * math.pi / SLOW.w, 721)])
    inside = (x >= m.lowerPositionLimit - 1e-12) & (x <= m.upperPositionLimit + 1e-12)
    assert inside[:, 0].all() and inside[:, 1].all()
    assert 0.55 < 1.0 - inside[:, 2].mean() < 0.75      # as documented in JOINT_LIMITS


def test_pinocchio_from_a_recorded_robot_description_has_the_models_dynamics(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from graph_common import conventions as rc
    from scenarios.backends.inprocess import record
    from scenarios.config import find_scenario, load_scenario, resolve
    r = resolve(load_scenario(find_scenario("fault")), controllers=["pid"], duration_s=0.1,
                output_dir=str(tmp_path))
    record(r, "pid", tmp_path / "pid.mcap")
    with open(tmp_path / "pid.mcap", "rb") as f:
        texts = [msg.data for _, _, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[rc.TOPIC_ROBOT_DESCRIPTION])]
    assert len(texts) == 1
    assert_same_dynamics(texts[0])
