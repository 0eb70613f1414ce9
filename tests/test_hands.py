"""Every registered hand: its description is consistent, it closes on a box and holds it, its negative
controls fail, MJX agrees with C MuJoCo on its probe set; the Barrett's trial is the Barrett's."""

import math

import numpy as np
import pytest
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.hand import DEFAULT_HAND, HANDS, Hand, get_hand
from catgrasp_jax.objects.base import Part, Primitive, build_object
from catgrasp_jax.sim.api import run_trials
from catgrasp_jax.sim.setup import build_setup
from catgrasp_jax.sim.trial import (
    COLLISION,
    FAILURE,
    SUCCESS,
    TrialConfig,
    initial_qpos,
    initial_qpos_rows,
    open_controls,
)

#: How far each hand's palm stands from the box's face in a side grasp [m] (a new hand adds its line):
#: the Barrett's fingers wrap the box from a palm 25 mm off it; the Franka Hand's pads (45 mm out)
#: straddle its centre from a palm 20 mm off the face; the 2F-85's pads meet a 5 cm box 90 mm out.
SIDE_STANDOFF = {"barrett": 0.025, "franka": 0.020, "robotiq_2f85": 0.065}
HALF = np.array([0.025, 0.025, 0.05])  # a 5 x 5 x 10 cm box, 0.175 kg


@pytest.fixture(scope="module")
def box():
    mesh = trimesh.creation.box(2.0 * HALF)
    mesh.apply_translation([0.0, 0.0, HALF[2]])
    return build_object("box", "box", {}, [Primitive("box", HALF, np.array([0.0, 0.0, HALF[2]]))], [Part(mesh, 700.0)])


@pytest.fixture(scope="module", params=sorted(HANDS))
def hand_setup(request, box):
    return build_setup(box, hand=request.param)


def _side(hand: str, back: float = 0.0, beside: float = 0.0, height: float = 0.05) -> np.ndarray:
    """A side grasp along +x at the box's mid height, ``back`` further off, ``beside`` along y."""
    return np.array([-(HALF[0] + SIDE_STANDOFF[hand] + back), beside, height, 0.0, math.pi / 2, 0.0])


def test_every_registered_hand_is_described_consistently(hand_setup):
    hand, names, model = hand_setup.hand, hand_setup.names, hand_setup.model
    assert isinstance(hand, Hand) and get_hand(hand.name) is HANDS[hand.name] and hash(hand) == hash(HANDS[hand.name])
    assert hand.name in SIDE_STANDOFF, "a registered hand needs its side-grasp standoff here"
    assert len(names.joints) == len(hand_setup.finger_qpos) and model.nu == len(names.actuators)
    pre = len(hand.preshape_names)
    assert len(hand.preshape_range) == pre and hand.close_max > 0 and hand.force_limit > 0
    # the open pose lies within the joints' ranges, the open controls within the actuators' ranges
    palm7, object7 = (np.array(q, np.float32) for q in ([0, 0, 0.3, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0, 0]))
    q0 = np.asarray(initial_qpos(hand_setup, palm7, object7, 0.0))
    # the C back end's NumPy rows are the JAX program's bits (every trial starts from the same state)
    rng = np.random.default_rng(3)
    h7, o7 = rng.normal(size=(5, 7)), rng.normal(size=(5, 7))
    spreads = rng.uniform(*(hand.preshape_range[0] if pre else (0.0, 0.0)), 5)
    rows = initial_qpos_rows(hand_setup, h7, o7, spreads)
    for k in range(5):
        jax_row = initial_qpos(hand_setup, *(np.asarray(a, np.float32) for a in (h7[k], o7[k], spreads[k])))
        assert rows.dtype == np.float64 and np.array_equal(rows[k], np.asarray(jax_row, np.float64))
    for name, adr in zip(names.joints, hand_setup.finger_qpos, strict=True):
        lo, hi = model.joint(name).range
        assert lo - 1e-6 <= q0[adr] <= hi + 1e-6
    ctrl = open_controls(hand_setup, np.float64(0.0))
    assert ctrl.shape == (model.nu,) and np.all(ctrl >= model.actuator_ctrlrange[:, 0] - 1e-9)
    assert np.all(ctrl <= model.actuator_ctrlrange[:, 1] + 1e-9)
    # the closing program: a finger with share 0 keeps its open target; the command's end closes past the
    # open targets; the lock holds where the joints stand, within the targets' range
    shares = np.ones(hand.fingers)
    shares[0] = 0.0
    start, end = hand.drive(np.float64(0.0), None), hand.drive(np.float64(hand.close_max), shares)
    moved = ~np.isclose(start, end)
    assert moved.any() and not np.allclose(end, hand.drive(np.float64(hand.close_max), None))
    locked = hand.lock(q0[hand_setup.finger_qpos], shares)
    assert np.allclose(locked[~moved], start[~moved])  # the finger that never closed stays open
    assert locked.shape == start.shape
    driven = model.actuator_ctrlrange[pre:]
    assert np.all(locked >= driven[:, 0] - 1e-6) and np.all(locked <= driven[:, 1] + 1e-6)
    assert np.allclose(hand.palm_in_flange[3], [0, 0, 0, 1]) and hand.tcp.shape == (3,)
    command = hand.command(np.zeros(max(pre, 1)))  # the robot answer's hand command
    assert command["name"] == hand.name and command["fingers"] == hand.fingers
    assert command["close_command"] == hand.close_max and command["force_limit"] == hand.force_limit
    if hand.fingers == 2:  # a gripper's driver takes a width: the open pads' full stroke
        assert command["open_width"] == pytest.approx(2 * hand.half_stroke, abs=1e-6)
        assert 0.07 < command["open_width"] < 0.09  # the Franka Hand's 80 mm, the 2F-85's 85 mm
    else:
        assert "open_width" not in command
    assert set(hand.preshape_names) <= set(command)


def test_every_hand_closes_on_a_box_and_holds_it_and_its_negative_controls_fail(hand_setup):
    name, hand = hand_setup.hand.name, hand_setup.hand
    poses = np.stack([_side(name), _side(name, beside=0.4), _side(name, back=0.10)])
    closing = np.ones((3, hand.fingers))
    res = run_trials(
        hand_setup,
        np.concatenate([poses, poses[:1]]),
        fingers=np.concatenate([closing, np.zeros((1, hand.fingers))]),
        backend="mujoco",
    )
    assert res.outcome[0] == SUCCESS and res.contacts[0] >= 2 and res.epsilon[0] > 0.0, res
    assert res.outcome[1] == FAILURE and res.contacts[1] == 0  # closing on air, 0.4 m beside the box
    assert res.outcome[2] == FAILURE  # 10 cm further back: the fingers end short of it
    assert res.outcome[3] == FAILURE  # at the grasp, the fingers never close
    through = _side(name, back=-(HALF[0] + SIDE_STANDOFF[name]))  # the palm at the box's centre
    assert run_trials(hand_setup, through, backend="mujoco").outcome[0] == COLLISION


@pytest.mark.slow
def test_mjx_agrees_with_c_mujoco_on_every_hands_box_probes(hand_setup):
    name = hand_setup.hand.name
    rng = np.random.default_rng(0)
    back, beside, height = (rng.uniform(lo, hi, 12) for lo, hi in ((-0.01, 0.04), (-0.03, 0.03), (0.02, 0.09)))
    poses = np.stack([_side(name, b, s, h) for b, s, h in zip(back, beside, height, strict=True)])
    poses[6:, 5] = rng.uniform(-0.6, 0.6, 6)  # turned about the approach
    config = TrialConfig.quick()
    ref = run_trials(hand_setup, poses, config=config, backend="mujoco")
    mjx = run_trials(hand_setup, poses, config=config, backend="mjx")
    assert len(set(ref.outcome.tolist())) >= 2  # the probes hold successes and failures
    assert np.mean(ref.outcome == mjx.outcome) >= 10 / 12, (ref.outcome, mjx.outcome)


def test_the_default_hand_is_the_barrett_and_unknown_or_bad_inputs_are_refused(box):
    assert DEFAULT_HAND.name == "barrett" and build_setup(box).hand is DEFAULT_HAND
    with pytest.raises(CatgraspInputError, match="unknown hand 'shadow'"):
        get_hand("shadow")
    gripper = build_setup(box, hand="franka")
    with pytest.raises(CatgraspInputError, match="no pre-shape"):
        run_trials(gripper, _side("franka"), spread=0.5, backend="mujoco")
    with pytest.raises(CatgraspInputError, match=r"\(2,\) or \(N, 2\)"):
        run_trials(gripper, _side("franka"), fingers=np.ones(3), backend="mujoco")
    with pytest.raises(CatgraspInputError, match="spread must lie in"):
        run_trials(build_setup(box), _side("barrett"), spread=4.0, backend="mujoco")


def test_a_model_names_its_hand_and_an_unknown_one_is_refused_on_load(tmp_path):
    import json

    from catgrasp_jax.data import default_model
    from catgrasp_jax.sim.category import simulated
    from catgrasp_jax.training.store import load_model, save_model

    model = default_model("bottle")
    assert get_hand(model.hand) is DEFAULT_HAND  # the shipped models name the Barrett as before the registry
    assert simulated(model).setups[0].hand is DEFAULT_HAND
    path = tmp_path / "bottle"
    save_model(model, path)
    meta = json.loads((path / "model.json").read_text())
    meta["hand"] = "shadow_hand"
    (path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(CatgraspInputError, match="unknown hand 'shadow_hand'"):
        load_model(path)
    from catgrasp_jax.data import SHIPPED_HANDS, default_model_path

    assert default_model_path("mug", "barrett_bh8_282") == default_model_path("mug")
    for name in set(HANDS) - set(SHIPPED_HANDS):  # a hand without shipped models says how to train them
        with pytest.raises(CatgraspInputError, match=f"catgrasp train --hand {name}"):
            default_model("mug", name)


def test_the_command_line_offers_every_registered_hand():
    from catgrasp_jax.cli import HAND_CHOICES, build_parser

    assert sorted(HAND_CHOICES) == sorted(HANDS)  # the parser's spelled-out names are the registry's
    args = build_parser().parse_args(["train", "--out", "x", "--hand", "robotiq_2f85"])
    assert args.hand == "robotiq_2f85"
    commands = build_parser()._subparsers._group_actions[0].choices
    for command in ("train", "demo", "render"):
        option = next(a for a in commands[command]._actions if a.dest == "hand")
        assert sorted(option.choices) == sorted(HANDS) and option.default == DEFAULT_HAND.name


def test_every_hand_draws_alone_and_its_fingers_close(hand_setup, tmp_path):
    from catgrasp_jax.sim.render import render_hand

    path = render_hand(tmp_path / f"{hand_setup.hand.name}.png", hand=hand_setup.hand, seconds=0.3)
    assert path.exists() and path.stat().st_size > 10_000


def test_scores_use_the_planning_hand(monkeypatch, box):
    """``score_grasps`` builds its trial scenes with the hand and the physics it is given (the model's),
    not the Barrett's in the defaults."""
    from catgrasp_jax.experiments import scoring
    from catgrasp_jax.physics import PhysicsConfig

    built = []
    physics = PhysicsConfig(iterations=7)

    def setup(obj, given=PhysicsConfig(), hand=None):
        built.append((get_hand(hand).name, given))
        raise RuntimeError("stop after the scene")

    monkeypatch.setattr(scoring, "build_setup", setup)
    case = type("Case", (), {"obj": box, "pose": np.zeros(6)})()
    for name in sorted(HANDS):
        with pytest.raises(RuntimeError, match="stop after"):
            scoring.score_grasps([case], np.zeros((1, 6)), np.zeros(1), hand=name, physics=physics)
    assert built == [(name, physics) for name in sorted(HANDS)]
