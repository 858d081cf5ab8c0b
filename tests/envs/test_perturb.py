"""Perturbations of the LIBERO-style and Bridge-like envs (dsd_bench.envs.perturb, perturb_scene, paraphrases):
each axis checked against what its docstring says it does, measured on the env's own model and data; level 0 is
the unperturbed env bit for bit; each axis draws from its own stream; errors."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.envs import perturb as P  # noqa: E402
from dsd_bench.envs.libero_scene import footprint_radius  # noqa: E402
from dsd_bench.envs.libero_style import LiberoStyleEnv, get_task  # noqa: E402
from dsd_bench.envs.libero_tasks import INSTRUCTION_CHARSET, suite_tasks  # noqa: E402
from dsd_bench.envs.bridge_tasks import BRIDGE_TASKS  # noqa: E402
from dsd_bench.envs.paraphrases import PARAPHRASES, paraphrase  # noqa: E402
from dsd_bench.envs.perturb_scene import CLEARANCE, distractor_objects  # noqa: E402
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError  # noqa: E402

SPATIAL, OBJECT, BRIDGE = "DSD/LIBERO-Spatial-v0", "DSD/LIBERO-Object-v0", "DSD/Bridge-v0"


def _env(env_id=OBJECT, task_id=3, **kw):
    return gym.make(env_id, task_id=task_id, obs_mode=kw.pop("obs_mode", "state"), **kw).unwrapped


def _pair(perturb, env_id=OBJECT, task_id=3, seed=11, init_state=4, **kw):
    """(control env, perturbed env, control reset obs, perturbed reset obs) from the same seed and state."""
    base, env = _env(env_id, task_id, **kw), _env(env_id, task_id, perturb=perturb, **kw)
    options = {"init_state": init_state}
    return base, env, base.reset(seed=seed, options=options)[0], env.reset(seed=seed, options=options)[0]


# -- the spec -----------------------------------------------------------------------------------------------
def test_check_perturb_is_canonical():
    assert P.check_perturb(None) == P.check_perturb([]) == P.check_perturb({"layout": 0}) == {}
    got = P.check_perturb(["dynamics:1", "layout:2", ("camera", 3)])
    assert got == {"layout": 2, "camera": 3, "dynamics": 1} and list(got) == ["layout", "camera", "dynamics"]
    assert P.check_perturb("robot-init:1") == {"robot-init": 1}
    assert P.perturb_args(got) == ["layout:2", "camera:3", "dynamics:1"]
    assert P.check_perturb(P.perturb_args(got)) == got
    assert set(P.ENV_AXES[BRIDGE]) == set(P.AXES) - {"distractor"}


@pytest.mark.parametrize("value, error, match", [
    ("lay:1", UnknownNameError, r"^perturb: unknown axis 'lay'; expected one of \['layout', "),
    ({"layout": 4}, OutOfRangeError, r"^perturb: layout: expected a level in 0\.\.3, received 4$"),
    ({"layout": -1}, OutOfRangeError, r"received -1$"),
    ({"layout": True}, OutOfRangeError, r"received True$"),
    ({"layout": 1.0}, OutOfRangeError, r"received 1\.0$"),
    (["layout:1", "layout:2"], UnknownNameError, r"axis 'layout' given twice"),
    ("layout", ArgumentTypeError, r"expected AXIS:LEVEL .* received 'layout'$"),
    ("layout:x", ArgumentTypeError, r"received 'layout:x'$"),
    (3, ArgumentTypeError, r"expected a dict \{axis: level\} or AXIS:LEVEL strings, received int 3$"),
    ([3], ArgumentTypeError, r"expected \(axis, level\) pairs, received 3$"),
])
def test_check_perturb_errors(value, error, match):
    with pytest.raises(error, match=match):
        P.check_perturb(value)


def test_axes_an_env_lacks_are_refused():
    with pytest.raises(UnknownNameError, match=r"^perturb: DSD/Bridge-v0 has no axis 'distractor'; expected one of"):
        P.check_perturb({"distractor": 1}, BRIDGE)
    with pytest.raises(UnknownNameError, match=r"DSD/LightTrack-v0 takes no perturbation"):
        P.check_perturb({"layout": 1}, "DSD/LightTrack-v0")
    assert P.check_perturb({"distractor": 0}, BRIDGE) == {}
    with pytest.raises(UnknownNameError, match="has no axis 'distractor'"):
        gym.make(BRIDGE, perturb={"distractor": 2})


def test_streams_are_per_axis_seed_and_reset():
    draw = lambda *a: float(P.axis_rng(*a).random())  # noqa: E731
    assert draw("layout", 3) == draw("layout", 3, 0)
    assert len({draw("layout", 3), draw("camera", 3), draw("layout", 4), draw("layout", 3, 1)}) == 4
    streams = P.EpisodeStreams()
    streams.reset(9)
    first = float(streams.rng("dynamics").random())
    streams.reset(None)
    assert (streams.seed, streams.k) == (9, 1) and float(streams.rng("dynamics").random()) == draw("dynamics", 9, 1)
    streams.reset(9)
    assert float(streams.rng("dynamics").random()) == first


# -- level 0 and pairing -------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id, task_id", [(SPATIAL, 3), (BRIDGE, 1)])
def test_level_zero_is_the_unperturbed_env_bit_for_bit(env_id, task_id):
    base, zero = _env(env_id, task_id), _env(env_id, task_id, perturb={a: 0 for a in P.AXES if a != "distractor"})
    assert zero._perturbation is None and base._perturbation is None and zero.perturb == {}
    rng = np.random.default_rng(0)
    for env in (base, zero):
        env.reset(seed=5)
    for _ in range(15):
        a = rng.uniform(-0.03, 0.03, 7)
        for x, y in zip(base.step(a)[0].values(), zero.step(a)[0].values()):
            assert np.array_equal(x, y)
    assert np.array_equal(base.data.qpos, zero.data.qpos) and np.array_equal(base.data.qvel, zero.data.qvel)


def test_a_perturbed_reset_starts_from_the_controls_state_and_leaves_np_random_alone():
    base, env, ref, obs = _pair({"robot-init": 2, "dynamics": 2, "action-noise": 1})
    assert np.array_equal(ref["objects"], obs["objects"]) and not np.array_equal(ref["state"], obs["state"])
    assert base.np_random.bit_generator.state == env.np_random.bit_generator.state
    # an unseeded init-state draw after it is the control's too
    assert base.reset()[1]["init_state"] == env.reset()[1]["init_state"]


def test_the_same_seed_gives_the_same_perturbation_and_another_seed_another():
    env = _env(perturb={"layout": 2, "robot-init": 1})
    a = env.reset(seed=1, options={"init_state": 0})[0]
    b = env.reset(seed=2, options={"init_state": 0})[0]
    c = env.reset(seed=1, options={"init_state": 0})[0]
    assert np.array_equal(a["objects"], c["objects"]) and np.array_equal(a["state"], c["state"])
    assert not np.array_equal(a["objects"], b["objects"])


def test_an_axis_draws_the_same_whichever_others_are_on():
    one = _env(perturb={"layout": 2})
    both = _env(perturb={"layout": 2, "dynamics": 3, "action-noise": 2})
    x = one.reset(seed=8, options={"init_state": 1})[0]["objects"]
    y = both.reset(seed=8, options={"init_state": 1})[0]["objects"]
    assert np.array_equal(x, y)


# -- each axis against its meaning ---------------------------------------------------------------------------
@pytest.mark.parametrize("level", [1, 3])
def test_layout_moves_each_standing_object_by_the_levels_distance(level):
    base, env, ref, obs = _pair({"layout": level}, SPATIAL, task_id=3)   # the bowl stands on the cookie box
    spec, d = get_task("spatial", 3), P.LAYOUT_SHIFT[level]
    slot = {o.name: i for i, o in enumerate(spec.objects)}
    shift = {n: obs["objects"][7 * i:7 * i + 2].astype(float) - ref["objects"][7 * i:7 * i + 2] for n, i in slot.items()}
    support = {p.obj: p.on for p in spec.placements}
    for name, on in support.items():
        if on is None:
            assert abs(np.hypot(*shift[name]) - d) < 1e-6, name
    assert np.allclose(shift["black_bowl"], shift["cookie_box"], atol=1e-6)
    assert np.array_equal(obs["objects"][7 * slot["black_bowl"] + 2], ref["objects"][7 * slot["black_bowl"] + 2])
    xy = [obs["objects"][7 * slot[n]:7 * slot[n] + 2].astype(float) for n, on in support.items() if on is None]
    radii = [footprint_radius(spec.object(n)) for n, on in support.items() if on is None]
    for i in range(len(xy)):
        for j in range(i):
            assert np.hypot(*(xy[i] - xy[j])) > radii[i] + radii[j] + CLEARANCE - 1e-6


def test_layout_leaves_objects_on_fixtures_where_they_are():
    base, env, ref, obs = _pair({"layout": 2}, SPATIAL, task_id=4)   # the bowl in the top drawer
    i = [o.name for o in get_task("spatial", 4).objects].index("black_bowl")
    assert np.array_equal(obs["objects"][7 * i:7 * i + 7], ref["objects"][7 * i:7 * i + 7])


def test_robot_init_offsets_each_joint_within_the_levels_range():
    base, env, ref, obs = _pair({"robot-init": 2})
    c = env.controller
    offset = env.data.qpos[c.qpos_idx] - base.data.qpos[c.qpos_idx]
    assert np.all(np.abs(offset) <= P.ROBOT_INIT[2]) and np.abs(offset).max() > 0.1 * P.ROBOT_INIT[2]
    assert np.allclose(c.goal_pos, c.tcp_pos) and np.array_equal(obs["state"][6], ref["state"][6])


def test_distractors_are_other_objects_on_the_free_table_and_shown_in_the_empty_slots():
    kinds = distractor_objects("object", 3, 3)
    assert kinds == distractor_objects("object", 3, 3) and len(kinds) == 3
    own = {o.name for o in get_task("object", 3).objects}
    assert all(o.name == f"distractor_{k}" for k, o in enumerate(kinds))
    suite_objects = {(o.kind, o.size, o.rgba) for t in suite_tasks("object") for o in t.objects if o.name not in own}
    assert all((o.kind, o.size, o.rgba) in suite_objects for o in kinds) and not {o.kind for o in kinds} & {"basket"}
    base, env, ref, obs = _pair({"distractor": 3})
    n = len(own)
    assert np.array_equal(obs["objects"][:7 * n], ref["objects"][:7 * n]) and not ref["objects"][7 * n:56].any()
    placed = obs["objects"][7 * n:56].reshape(3, 7)
    assert np.all(np.abs(placed[:, 2]) < 0.002)   # standing on the table
    everyone = [(footprint_radius(o), obs["objects"][7 * i:7 * i + 2].astype(float))
                for i, o in enumerate(list(get_task("object", 3).objects) + list(kinds))]
    for i in range(n, len(everyone)):
        for j in range(i):
            assert np.hypot(*(everyone[i][1] - everyone[j][1])) > everyone[i][0] + everyone[j][0] + CLEARANCE - 1e-6
    assert env.model.nbody == base.model.nbody + 3


def test_language_shows_the_levels_paraphrase_and_never_the_original():
    for level in (1, 2, 3):
        env = _env(perturb={"language": level})
        original = get_task("object", 3).instruction
        obs = env.reset(seed=0)[0]
        assert obs["instruction"] == PARAPHRASES[original][level - 1] != original
        assert env.step(np.zeros(7))[0]["instruction"] == obs["instruction"]
        assert original not in repr(env._obs())


def test_every_task_has_three_distinct_paraphrases_the_text_space_accepts():
    instructions = [t.instruction for s in ("spatial", "object", "goal", "long") for t in suite_tasks(s)]
    instructions += [t.instruction for t in BRIDGE_TASKS]
    assert sorted(instructions) == sorted(PARAPHRASES) and len(instructions) == 44
    for original, texts in PARAPHRASES.items():
        assert len(set(texts)) == 3 and original not in texts
        assert all(set(t) <= INSTRUCTION_CHARSET and len(t) <= 160 for t in texts)
    with pytest.raises(UnknownNameError, match=r"no paraphrases of the instruction 'fly'"):
        paraphrase("fly", 1)
    with pytest.raises(OutOfRangeError, match=r"expected a level in 1\.\.3, received 0"):
        paraphrase("turn on the stove", 0)


def test_obs_noise_has_the_levels_std_on_the_observed_channels_only():
    base, env, _, _ = _pair({"obs-noise": 3})
    diffs = []
    for _ in range(200):
        ref, obs = base._obs(), env._obs()
        diffs.append(np.concatenate([obs["state"] - ref["state"], obs["objects"] - ref["objects"]]).astype(float))
    diffs = np.array(diffs)
    frac, s = P.OBS_NOISE[3], P.CHANNEL_SPREAD
    n = len(get_task("object", 3).objects)
    std = diffs.std(axis=0)
    assert np.allclose(std[:3], frac * s["position"], rtol=0.2) and np.allclose(std[3:6], frac * s["angle"], rtol=0.2)
    objects = std[7:]
    assert np.allclose(objects[[7 * i + j for i in range(n) for j in range(3)]], frac * s["position"], rtol=0.2)
    assert np.allclose(objects[[7 * i + j for i in range(n) for j in range(3, 7)]], frac * s["quaternion"], rtol=0.2)
    assert not objects[7 * n:].any()   # empty slots, and an object scene's absent fixtures: no noise


def test_obs_noise_reaches_the_fixture_joints_a_scene_has():
    base, env, _, _ = _pair({"obs-noise": 3}, "DSD/LIBERO-Goal-v0", task_id=0)
    d = np.array([(env._obs()["objects"] - base._obs()["objects"]).astype(float) for _ in range(200)])
    std, frac = d[:, 56:].std(axis=0), P.OBS_NOISE[3]
    assert np.allclose(std[:3], frac * P.CHANNEL_SPREAD["slide"], rtol=0.2)        # the three drawers
    assert np.allclose(std[3], frac * P.CHANNEL_SPREAD["hinge"], rtol=0.2)         # the stove knob


def test_obs_noise_on_images():
    base, env, ref, obs = _pair({"obs-noise": 2}, obs_mode="image", cameras=("agentview",), width=24, height=24)
    diff = obs["agentview"].astype(float) - ref["agentview"]
    assert obs["agentview"].dtype == np.uint8 and abs(diff[(ref["agentview"] > 20) & (ref["agentview"] < 235)].std()
                                                      - P.IMAGE_NOISE[2]) < 1.0


def _quat_angle(q1, q2) -> float:
    return float(2 * np.arccos(min(1.0, abs(float(np.dot(q1, q2))))))


def test_camera_moves_and_turns_the_fixed_camera_by_the_levels_amounts():
    base, env, ref, obs = _pair({"camera": 2}, obs_mode="image", cameras=("agentview",), width=24, height=24)
    c = base.model.camera("agentview").id
    shift, degrees = P.CAMERA_SHIFT[2]
    assert abs(np.linalg.norm(env.model.cam_pos[c] - base.model.cam_pos[c]) - shift) < 1e-9
    assert abs(_quat_angle(env.model.cam_quat[c], base.model.cam_quat[c]) - np.deg2rad(degrees)) < 1e-6
    assert not np.array_equal(obs["agentview"], ref["agentview"]) and np.array_equal(obs["state"], ref["state"])
    w = base.model.camera("wrist").id
    assert np.array_equal(env.model.cam_pos[w], base.model.cam_pos[w])


def test_lighting_moves_the_light_and_scales_every_intensity_within_the_levels_factor():
    base, env, _, _ = _pair({"lighting": 3})
    key = base.model.light("key").id
    shift, top = P.LIGHTING[3]
    assert abs(np.linalg.norm(env.model.light_pos[key] - base.model.light_pos[key]) - shift) < 1e-9
    factor = env.model.light_diffuse[key] / base.model.light_diffuse[key]
    assert np.allclose(factor, factor[0]) and 1 / top <= factor[0] <= top and factor[0] != 1
    assert np.allclose(env.model.vis.headlight.diffuse / base.model.vis.headlight.diffuse, factor[0])


def test_dynamics_scales_object_masses_and_all_friction_and_restores_before_each_draw():
    base, env, _, _ = _pair({"dynamics": 2})
    top = P.DYNAMICS[2]
    bodies = [base.model.body(o.name).id for o in get_task("object", 3).objects]
    ratio = env.model.body_mass[bodies] / base.model.body_mass[bodies]
    assert np.all((ratio >= 1 / top) & (ratio <= top)) and len(set(np.round(ratio, 12))) == len(bodies)
    assert np.allclose(env.model.body_inertia[bodies] / base.model.body_inertia[bodies], ratio[:, None])
    others = np.setdiff1d(np.arange(base.model.nbody), bodies)
    assert np.array_equal(env.model.body_mass[others], base.model.body_mass[others])
    f = env.model.geom_friction / base.model.geom_friction
    assert np.allclose(f, f[0, 0]) and 1 / top <= f[0, 0] <= top
    first = env.model.body_mass.copy()
    env.reset(seed=12, options={"init_state": 4})
    env.reset(seed=11, options={"init_state": 4})
    assert np.array_equal(env.model.body_mass, first)


def test_action_noise_adds_the_streams_gaussian_to_the_commanded_step():
    base, env, _, _ = _pair({"action-noise": 3}, seed=21)
    a = np.array([0.01, -0.01, 0.0, 0.0, 0.0, 0.0, -1.0])
    kept = a.copy()
    goal0 = env.controller.goal_pos.copy()
    base.step(a)
    env.step(a)
    assert np.array_equal(a, kept)
    rng, (pos, rot) = P.axis_rng("action-noise", 21), P.ACTION_NOISE[3]
    expected = rng.normal(0.0, pos, 3)
    assert np.allclose(env.controller.goal_pos - goal0, a[:3] + expected, atol=1e-12)
    assert np.allclose(base.controller.goal_pos - goal0, a[:3], atol=1e-12)


def test_an_infeasible_draw_is_refused_when_the_scene_is_built(monkeypatch):
    monkeypatch.setattr("dsd_bench.envs.perturb_scene.LAYOUT_SHIFT", (0.0, 2.0, 2.0, 2.0))
    env = _env(perturb={"layout": 1})
    with pytest.raises(P.InfeasiblePerturbationError, match=r"^perturb: layout:1: no feasible draw in 200 \(seed 3, "
                                                            r"reset 0\); expected a lower level$"):
        env.reset(seed=3)


def test_bridge_layout_moves_source_and_target():
    base, env, ref, obs = _pair({"layout": 1}, BRIDGE, task_id=0, init_state=2)
    for i in (0, 1):
        assert abs(np.hypot(*(obs["objects"][7 * i:7 * i + 2].astype(float) - ref["objects"][7 * i:7 * i + 2]))
                   - P.LAYOUT_SHIFT[1]) < 1e-6
    assert _env(BRIDGE, 0, perturb={"language": 3}).reset(seed=0)[0]["instruction"] == "move the orange vegetable onto the dish"


@pytest.mark.parametrize("env_id, perturb", [
    (SPATIAL, {"layout": 1, "distractor": 2, "language": 2, "obs-noise": 1, "dynamics": 1, "action-noise": 1,
               "robot-init": 1}),
    (BRIDGE, {"layout": 1, "obs-noise": 3, "robot-init": 1, "language": 1}),
])
def test_check_env_perturbed(env_id, perturb):
    check_env(_env(env_id, 0, perturb=perturb), skip_render_check=True)


def test_the_scripted_expert_solves_a_perturbed_episode():
    from dsd_bench.experts.libero import ScriptedLiberoPolicy
    from dsd_bench.experts.protocol import TaskInfo

    env = LiberoStyleEnv("object", 3, obs_mode="state", perturb={"layout": 1, "distractor": 1, "obs-noise": 1})
    policy = ScriptedLiberoPolicy("object")
    policy.reset(TaskInfo("libero-object", 3, "", seed=0))
    obs, info = env.reset(seed=0, options={"init_state": 0})
    for _ in range(env.max_steps):
        obs, _, terminated, truncated, info = env.step(policy.act(obs)[0])
        if terminated or truncated:
            break
    assert info["is_success"]
    assert mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, "distractor_0") >= 0
