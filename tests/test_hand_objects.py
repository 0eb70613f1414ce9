"""The Barrett hand model and the procedural objects."""

import mujoco
import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.hand import BARRETT, barrett_spec, coupled_distal
from catgrasp_jax.objects import DEFAULT_SET_SIZES, default_set, make_object
from catgrasp_jax.objects.mug import make_mug


@pytest.fixture(scope="module")
def hand():
    spec, names = barrett_spec()
    return spec.compile(), names


def test_hand_joint_ranges_and_dimensions(hand):
    m, names = hand
    for j in names.proximal_joints:
        np.testing.assert_allclose(m.joint(j).range, [0.0, np.deg2rad(144.0)])
    for j in names.spread_joints:
        np.testing.assert_allclose(m.joint(j).range, [0.0, np.pi])
    for j in names.distal_joints:
        np.testing.assert_allclose(m.joint(j).range, [np.deg2rad(40.0), np.deg2rad(144.0 / 3 + 40.0)])
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for i in (1, 2, 3):  # knuckle -> distal joint = the 70 mm proximal link
        prox, dist = m.body(f"hand/proximal{i}").id, m.body(f"hand/distal{i}").id
        assert np.linalg.norm(d.xpos[dist] - d.xpos[prox]) == pytest.approx(BARRETT.proximal, abs=1e-9)
    for i in (1, 2):  # spread axis -> knuckle = 50 mm
        base, prox = m.body(f"hand/knuckle{i}").id, m.body(f"hand/proximal{i}").id
        assert np.linalg.norm(d.xpos[prox] - d.xpos[base]) == pytest.approx(0.050, abs=1e-9)
    np.testing.assert_allclose(d.xpos[m.body("hand/knuckle1").id], [0.025, 0.0, -0.001], atol=1e-9)
    np.testing.assert_allclose(d.xpos[m.body("hand/proximal3").id], [0.0, -0.050, -0.001], atol=1e-9)


def test_hand_collision_geoms_are_capsules_and_boxes(hand):
    m, names = hand
    for g in names.collision_geoms:
        assert int(m.geom_type[m.geom(g).id]) in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_BOX))


def _drive(m, names, motor, spread, steps=1500, blocks=None):
    """Step the hand-only model with every finger's motor command at ``motor`` [rad] (proximal target
    ``motor``, distal ``coupled_distal(motor)``); ``blocks`` maps a joint name to an upper stop [rad]
    that a stiff spring enforces (an obstacle in the way of that link)."""
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.ctrl[:] = [spread] + [motor] * 3 + [float(coupled_distal(motor))] * 3
    for _ in range(steps):
        d.qfrc_applied[:] = 0.0
        for joint, stop in (blocks or {}).items():
            adr = m.jnt_dofadr[m.joint(joint).id]
            q = d.qpos[m.jnt_qposadr[m.joint(joint).id]]
            d.qfrc_applied[adr] = -200.0 * max(q - stop, 0.0) - 2.0 * d.qvel[adr] * (q > stop)
        mujoco.mj_step(m, d)
    return lambda j: d.qpos[m.jnt_qposadr[m.joint(j).id]]


def test_hand_closes_with_coupling_and_mirrored_spread(hand):
    m, names = hand
    assert names.actuators == tuple(f"hand/{a}" for a in ("spread", "flex1", "flex2", "flex3", "tip1", "tip2", "tip3"))
    q = _drive(m, names, np.deg2rad(90.0), np.deg2rad(60.0))
    for p, dj in zip(names.proximal_joints, names.distal_joints, strict=True):
        assert q(p) == pytest.approx(np.deg2rad(90.0), abs=np.deg2rad(3.0))
        assert q(dj) == pytest.approx(coupled_distal(q(p)), abs=np.deg2rad(1.5))
    assert q(names.spread_joints[0]) == pytest.approx(np.deg2rad(60.0), abs=np.deg2rad(3.0))
    assert q(names.spread_joints[1]) == pytest.approx(q(names.spread_joints[0]), abs=np.deg2rad(1.0))
    d = mujoco.MjData(m)  # the two spreading fingers turn in opposite senses: mirror images about x = 0
    d.qpos[:] = m.qpos0
    for j in names.spread_joints:
        d.qpos[m.jnt_qposadr[m.joint(j).id]] = np.deg2rad(60.0)
    mujoco.mj_forward(m, d)
    x1, x2 = d.xpos[m.body("hand/distal1").id], d.xpos[m.body("hand/distal2").id]
    np.testing.assert_allclose([x1[0], x1[1]], [-x2[0], x2[1]], atol=2e-3)


def test_breakaway_the_fingertip_closes_on_when_the_inner_link_is_stopped(hand):
    """The TorqueSwitch (GraspIt!'s BreakAwayDOF): a proximal link stopped at 40 deg stays there and
    its distal link goes on to the coupled angle of the motor command; the free fingers do not care."""
    m, names = hand
    motor = np.deg2rad(120.0)
    q = _drive(m, names, motor, 0.0, blocks={names.proximal_joints[0]: np.deg2rad(40.0)})
    assert q(names.proximal_joints[0]) == pytest.approx(np.deg2rad(40.0), abs=np.deg2rad(4.0))
    assert q(names.distal_joints[0]) == pytest.approx(coupled_distal(motor), abs=np.deg2rad(2.0))
    assert q(names.proximal_joints[1]) == pytest.approx(motor, abs=np.deg2rad(3.0))
    # With the old equality coupling the tip would have stopped with its link, at 40/3 + 40 deg.
    assert q(names.distal_joints[0]) > coupled_distal(np.deg2rad(40.0)) + np.deg2rad(20.0)


def test_servo_table_follows_the_gear_ratios():
    from catgrasp_jax.hand.barrett import servo_table

    table = servo_table()
    assert table.shape == (7, 4)
    np.testing.assert_allclose(table[4:, 1], 0.75 * table[1:4, 1])  # 93.75:1 against 125:1
    np.testing.assert_allclose(table[1:4, 1], BARRETT.flex_force)  # the three fingers are alike
    np.testing.assert_allclose(table[4:, 2:], [[np.deg2rad(40.0), coupled_distal(BARRETT.flex_max)]] * 3)


def test_default_sets_sizes_topology_and_meshes():
    for category, size in DEFAULT_SET_SIZES.items():
        objects = default_set(category)
        assert len(objects) == size
        assert len({o.topology for o in objects}) == 1, category
        assert len({o.name for o in objects}) == size
        for o in objects:
            assert set(o.topology) <= {"capsule", "box"}
            assert o.mass > 0 and np.all(np.linalg.eigvalsh(o.inertia) > 0)
            assert all(p.mesh.is_watertight for p in o.parts)
            lo, hi = o.mesh.bounds
            assert lo[2] == pytest.approx(0.0, abs=1e-9), "object frame: resting on z = 0"
            assert abs(lo[0] + hi[0]) < 0.2 and o.max_radius > 0
    assert DEFAULT_SET_SIZES == {"mug": 14, "bottle": 19, "hammer": 6, "knife": 2}


def test_generators_are_deterministic_and_vary():
    a, b = make_mug(3), make_mug(3)
    assert a.params == b.params
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    radii = {round(m.params["radius"], 4) for m in default_set("mug")}
    assert len(radii) == DEFAULT_SET_SIZES["mug"]
    plain = make_mug(3, handle=False)
    assert plain.topology == a.topology  # the handle-less mug still batches with the others
    assert plain.mass < a.mass and len(plain.parts) == 1


def test_object_errors():
    with pytest.raises(CatgraspInputError, match="unknown category"):
        make_object("teapot")
    with pytest.raises(ValueError, match="unknown mug parameters"):
        make_mug(0, spout=1.0)


def test_the_default_mugs_span_the_shape_space_and_the_paper_size_is_a_prefix():
    from catgrasp_jax.objects.categories import default_seeds, spanning_seeds
    from catgrasp_jax.objects.mug import ASPECT, MUG_RANGES

    seeds = default_seeds("mug")
    assert seeds == spanning_seeds(12) and len(set(seeds)) == 12 and max(seeds) < 500  # novel seeds: 500+
    assert default_seeds("mug", 7) == seeds[:7]  # farthest-point sampling: a smaller set is a prefix
    mugs = default_set("mug")[:12]  # the drawn mugs (the tall ones after them are drawn apart)
    for key, share in (("radius", 0.25), ("height", 0.25), ("wall", 0.25)):
        lo, hi = MUG_RANGES[key]
        values = np.array([m.params[key] for m in mugs])
        assert values.min() < lo + share * (hi - lo) and values.max() > hi - share * (hi - lo), key
    for m in mugs:  # the height stays within the aspect range of its diameter
        ratio = m.params["height"] / (2 * m.params["radius"])
        assert ASPECT[0] - 1e-9 <= ratio <= ASPECT[1] + 1e-9
    with pytest.raises(CatgraspInputError):
        spanning_seeds(0)


@pytest.mark.parametrize("overrides", [{}, {"taper": 0.25, "wall": 0.0025}, {"taper": -0.1, "wall": 0.0065}])
def test_a_mugs_collision_wall_is_as_thick_as_its_visual_wall(overrides):
    """Rays across the wall at three heights: the collision wall's outer and inner faces lie within 1 mm
    of the visual wall's (the 32-gon's corners), and the rim is at the visual rim's height."""
    import mujoco

    from catgrasp_jax.sim.setup import build_setup

    mug = make_mug(11, **overrides)
    setup = build_setup(mug)
    model, data = setup.model, mujoco.MjData(setup.model)
    data.qpos[setup.palm_qpos : setup.palm_qpos + 3] = [3.0, 3.0, 3.0]  # the hand out of the rays' way
    mujoco.mj_forward(model, data)
    p, own = mug.params, set(setup.object_geoms.tolist())
    geom = np.array([-1], dtype=np.int32)
    for z in (0.012, p["height"] / 2, p["height"] - 0.002):
        r_out = p["radius"] * (1 + p["taper"] * z / p["height"])
        for a in np.linspace(0.0, 2 * np.pi, 25)[:-1] + 0.03:
            if np.cos(a) > 0.8:
                continue  # the handle side
            u = np.array([np.cos(a), np.sin(a), 0.0])
            outer = 0.2 - mujoco.mj_ray(model, data, u * 0.2 + [0, 0, z], -u, None, 1, -1, geom)
            assert geom[0] in own
            inner = mujoco.mj_ray(model, data, np.array([0.0, 0.0, z]), u, None, 1, -1, geom)
            assert geom[0] in own
            assert -1e-4 < outer - r_out < 1e-3
            assert -1e-4 < inner - (r_out - p["wall"]) < 1e-3
    r_top = p["radius"] * (1 + p["taper"])
    start = np.array([0.0, r_top - p["wall"] / 2, 0.3])
    rim = 0.3 - mujoco.mj_ray(model, data, start, np.array([0.0, 0.0, -1.0]), None, 1, -1, geom)
    assert rim == pytest.approx(p["height"], abs=5e-4)


def test_tall_mugs_are_mugs_over_twice_as_tall_as_wide():
    """``make_tall_mug``: the mug's topology, within ``TALL_RANGES`` (beyond ``ASPECT``); the default
    mug set ends with two of them, the 7-mug set has none."""
    from catgrasp_jax.objects.mug import ASPECT, TALL_RANGES, make_tall_mug

    for seed in range(3):
        mug = make_tall_mug(seed)
        p = mug.params
        assert mug.topology == make_mug(0).topology and mug.category == "mug"
        assert TALL_RANGES["height"][0] <= mug.mesh.bounds[1][2] <= TALL_RANGES["height"][1] + 1e-9
        assert p["height"] / (2 * p["radius"]) > ASPECT[1]
    names = [o.name for o in default_set("mug")]
    assert names[-2:] == ["tall_mug_0", "tall_mug_1"] and len(names) == DEFAULT_SET_SIZES["mug"]
    assert not any(o.name.startswith("tall") for o in default_set("mug", size=7))


def test_mallets_are_hammers_with_a_square_head_at_the_handles_height():
    """``make_mallet``: the hammer's topology (it batches with the hammers), a square-section head
    within the mallet ranges, the handle's axis at the head's mid height; the default hammer set ends
    with two of them."""
    from catgrasp_jax.objects.tools import MALLET_RANGES, make_hammer, make_mallet

    for seed in range(3):
        mallet = make_mallet(seed)
        p = mallet.params
        assert mallet.topology == make_hammer(0).topology and mallet.category == "hammer"
        handle, grip, head = mallet.primitives
        assert head.size[0] == pytest.approx(head.size[2]) == pytest.approx(p["head_size"] / 2)
        assert MALLET_RANGES["head_size"][0] <= p["head_size"] <= MALLET_RANGES["head_size"][1]
        assert grip.pos[2] == pytest.approx(head.pos[2]) == pytest.approx(p["head_size"] / 2)
        assert mallet.mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-9)
        assert mallet.mesh.is_watertight and 0.2 < mallet.mass < 1.2
    names = [o.name for o in default_set("hammer")]
    assert names[-2:] == ["mallet_0", "mallet_1"] and len(names) == DEFAULT_SET_SIZES["hammer"]


def test_cans_are_bottles_whose_neck_is_the_lid():
    """``make_can``: a closed can of the bottle's topology (it batches with the bottles), its lid 4 mm
    inside the body, within the can ranges; the default bottle set ends with eight of them, spread over
    the can's radius and height (its corners and the middles of its edges)."""
    from catgrasp_jax.objects.bottle import CAN_RANGES, make_bottle, make_can

    for seed in range(4):
        can = make_can(seed)
        p = can.params
        assert can.topology == make_bottle(0).topology and can.category == "bottle"
        assert CAN_RANGES["radius"][0] <= p["radius"] <= CAN_RANGES["radius"][1]
        height = can.mesh.bounds[1][2]
        assert CAN_RANGES["height"][0] <= height <= CAN_RANGES["height"][1] + 1e-9
        assert p["neck_radius"] == pytest.approx(p["radius"] - 0.004)
        assert can.mesh.is_watertight and 0.1 < can.mass < 1.5
    from catgrasp_jax.objects.categories import DEFAULT_CANS, spanning_seeds

    seeds = spanning_seeds(DEFAULT_CANS, kind="can")
    names = [o.name for o in default_set("bottle")]
    assert names[-DEFAULT_CANS:] == [f"can_{k}" for k in seeds] and len(names) == DEFAULT_SET_SIZES["bottle"]
    sizes = np.array([[2 * make_can(k).params["radius"], make_can(k).mesh.bounds[1][2]] for k in seeds])
    lo = np.array([2 * CAN_RANGES["radius"][0], CAN_RANGES["height"][0]])
    span = np.array([2 * CAN_RANGES["radius"][1], CAN_RANGES["height"][1]]) - lo
    corners = (sizes - lo) / span
    for corner in ([0, 0], [0, 1], [1, 0], [1, 1]):  # every corner of the can space has a can near it
        assert np.min(np.linalg.norm(corners - corner, axis=1)) < 0.15
    with pytest.raises(CatgraspInputError, match="spanning set"):
        spanning_seeds(3, kind="bowl")
