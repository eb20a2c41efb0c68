"""quad_envs: Gymnasium API, physics against known values, the onboard controller, collisions, robustness."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

from quad_envs import ACTION_MODELS, WIND_MODES, ArmEnv, MultiQuadNavEnv, PotentialFieldPolicy, QuadHoverEnv, QuadrotorModel
from sb3_multicritic.plots import plot_trajectories

G = 9.81
DT = 1.0 / 30.0


def _fly(env, action, steps):
    """Step ``steps`` times with a constant action; returns the infos."""
    infos = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        infos.append(info)
        assert not terminated, info
    return infos


# ---------------------------------------------------------------------- Gymnasium API


FLEET_IDS = ["quad_envs/MultiQuadNav-v0", "quad_envs/QuadHover-v0"]


@pytest.mark.parametrize("env_id", FLEET_IDS)
@pytest.mark.parametrize("n_drones", [1, 2, 7, 14])
@pytest.mark.parametrize("action_model", ACTION_MODELS)
@pytest.mark.parametrize("wind", WIND_MODES)
def test_check_env(env_id, n_drones, action_model, wind):
    env = gym.make(env_id, n_drones=n_drones, action_model=action_model, wind=wind).unwrapped
    check_env(env, skip_render_check=True)
    env.close()


def test_reward_vector_convention_and_info():
    env = MultiQuadNavEnv(n_drones=3)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(env.action_space.sample())
    assert env.reward_space.shape == (3,)
    assert reward == pytest.approx(float(info["reward_vector"].sum()), rel=1e-5, abs=1e-6)
    terms = sum(info[f"reward_{name}"] for name in ("progress", "target", "proximity", "collision", "crash", "attitude"))
    np.testing.assert_allclose(terms, info["reward_vector"], rtol=1e-5, atol=1e-6)
    for key in ("alive", "collided", "crashed", "at_target", "distance_to_target", "collision_pairs", "positions"):
        assert key in info
    assert info["alive"].all()


def test_pickles_and_same_seed_same_trajectory():
    def trajectory(env):
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(0)
        observations = [obs]
        for _ in range(20):
            obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            observations.append(obs)
        return np.stack(observations)

    env = MultiQuadNavEnv(n_drones=2, wind="turbulence")
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(trajectory(env), trajectory(clone))
    other = trajectory(MultiQuadNavEnv(n_drones=2, wind="turbulence"))
    np.testing.assert_array_equal(trajectory(env), other)


@pytest.mark.parametrize(
    ("make", "attribute", "value"),
    [
        (lambda: QuadHoverEnv(n_drones=2, wind="gusts"), "n_drones", 2),
        (lambda: ArmEnv(period=3.0), "period", 3.0),
        (lambda: MultiQuadNavEnv(proximity_penalty=0.5, collision_penalty=30.0), "collision_penalty", 30.0),
    ],
    ids=["hover", "arm", "nav"],
)
def test_every_env_pickles_with_its_arguments(make, attribute, value):
    env = make()
    clone = pickle.loads(pickle.dumps(env))
    assert type(clone) is type(env) and clone.action_space == env.action_space
    assert getattr(clone, attribute) == value
    np.testing.assert_array_equal(env.reset(seed=1)[0], clone.reset(seed=1)[0])


def test_runs_in_subproc_vec_env():
    # "module:id" imports quad_envs in the worker processes too (they do not inherit the registry).
    venv = make_vec_env(
        "quad_envs:quad_envs/MultiQuadNav-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv, env_kwargs=dict(n_drones=2)
    )
    try:
        venv.reset()
        for _ in range(5):
            obs, rewards, dones, infos = venv.step(np.zeros((2, 6), dtype=np.float32))
        assert obs.shape == (2, 30) and infos[0]["reward_vector"].shape == (2,)
    finally:
        venv.close()


# ---------------------------------------------------------------------- physics


def test_model_known_values():
    model = QuadrotorModel()
    assert model.hover_rpm == pytest.approx(14_470, rel=2e-3)
    assert model.max_rpm == pytest.approx(21_700, rel=2e-3)
    assert 4 * model.kf * model.max_rpm**2 == pytest.approx(2.25 * model.mass * G, rel=1e-9)


def test_hover_rpm_holds_altitude():
    env = QuadHoverEnv()
    env.reset(seed=0, options=dict(starts=[[0.0, 0.0, 1.0]]))
    model = env.model
    hover_command = 2.0 * model.kf * model.hover_rpm**2 / model.max_rotor_thrust - 1.0
    infos = _fly(env, np.full(4, hover_command), 60)  # 2 s
    assert abs(env.positions[0, 2] - 1.0) < 0.01
    np.testing.assert_allclose(infos[-1]["rotor_rpm"][0], model.hover_rpm, rtol=1e-6)


def test_zero_thrust_falls_at_g():
    env = QuadHoverEnv(drag_coefficient=0.0, arena_height=5.0)
    env.reset(seed=0, options=dict(starts=[[0.0, 0.0, 2.5]]))
    _fly(env, -np.ones(4), 15)  # 0.5 s
    assert env.velocities[0, 2] == pytest.approx(-G * 0.5, rel=0.01)


def test_full_thrust_accelerates_at_thrust_to_weight_minus_one_g():
    env = QuadHoverEnv(drag_coefficient=0.0, arena_height=5.0)
    env.reset(seed=0, options=dict(starts=[[0.0, 0.0, 1.0]]))
    _fly(env, np.ones(4), 6)  # 0.2 s
    assert env.velocities[0, 2] == pytest.approx((2.25 - 1.0) * G * 0.2, rel=0.02)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_yaw_command_turns_the_right_way(sign):
    """Rotors 1 and 3 spin clockwise: speeding them up (and slowing 0 and 2) turns the drone counter-clockwise."""
    env = QuadHoverEnv(drag_coefficient=0.0)
    env.reset(seed=0, options=dict(starts=[[0.0, 0.0, 1.0]]))
    delta = 0.05 * sign * np.array([-1.0, 1.0, -1.0, 1.0])
    _fly(env, env.model.hover_command + delta, 10)
    yaw_rate = env.task.state[0, 0, 12]
    assert sign * yaw_rate > 0.5
    np.testing.assert_allclose(env.task.state[0, 0, 10:12], 0.0, atol=1e-6)  # no roll or pitch
    assert abs(env.positions[0, 2] - 1.0) < 0.01


def test_constant_wind_drifts_downwind():
    env = QuadHoverEnv(wind="constant", wind_strength=1.0)
    env.reset(seed=3, options=dict(starts=[[0.0, 0.0, 1.0]]))
    infos = _fly(env, np.full(4, env.model.hover_command), 30)
    wind = infos[-1]["wind"][0]
    drift = env.positions[0] - np.array([0.0, 0.0, 1.0])
    assert np.dot(drift, wind) / np.linalg.norm(wind) > 0.05
    assert abs(drift[0] * wind[1] - drift[1] * wind[0]) / np.linalg.norm(wind) < 0.02  # along the wind


# ---------------------------------------------------------------------- the direction controller


def test_zero_command_holds_position():
    env = MultiQuadNavEnv(n_drones=1, episode_seconds=10.0)
    env.reset(seed=0)
    start = env.positions.copy()
    _fly(env, np.zeros(3), 150)  # 5 s
    assert np.linalg.norm(env.positions - start) < 0.05


def test_zero_command_after_moving_stops_and_holds():
    env = MultiQuadNavEnv(n_drones=1, episode_seconds=10.0, arena_half_width=3.0)
    env.reset(seed=0, options=dict(starts=[[-1.0, 0.0, 1.0]]))
    _fly(env, [1.0, 0.0, 0.0], 30)
    _fly(env, np.zeros(3), 30)  # settle for 1 s
    held = env.positions.copy()
    _fly(env, np.zeros(3), 150)
    assert np.linalg.norm(env.positions - held) < 0.05


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_unit_command_reaches_speed_within_one_second_without_flipping(axis, sign):
    env = MultiQuadNavEnv(n_drones=1, arena_half_width=3.0, arena_height=4.0)
    env.reset(seed=0, options=dict(starts=[[0.0, 0.0, 2.0]]))
    command = np.zeros(3)
    command[axis] = sign
    tilts, speeds = [], []
    for _ in range(45):  # 1.5 s
        env.step(command.astype(np.float32))
        tilts.append(env.task.tilt()[0, 0])
        speeds.append(sign * env.velocities[0, axis])
    assert max(speeds[:30]) >= 0.95 * env.task.controller.max_speed  # within 1 s
    assert np.all(np.abs(np.array(speeds[30:]) - 1.0) < 0.05)  # and stays there
    assert max(tilts) < np.radians(45.0)


# ---------------------------------------------------------------------- collisions


def _head_on(**kwargs):
    env = MultiQuadNavEnv(n_drones=kwargs.pop("n_drones", 2), **kwargs)
    starts = [[-0.5, 0.0, 1.0], [0.5, 0.0, 1.0], [0.0, 1.0, 1.0]][: env.n_drones]
    env.reset(seed=0, options=dict(starts=starts))
    action = np.zeros(3 * env.n_drones, dtype=np.float32)
    action[0], action[3] = 1.0, -1.0
    return env, action


@pytest.mark.parametrize("collision_model", ["sphere", "bullet", "both"])
def test_head_on_collision_ends_the_episode(collision_model):
    env, action = _head_on(collision_model=collision_model)
    for _ in range(60):
        _, _, terminated, _, info = env.step(action)
        if terminated:
            break
    assert terminated and info["collided"][:2].all() and info["collision_pairs"] == [(0, 1)]
    np.testing.assert_array_equal(info["reward_collision"], [-10.0, -10.0])
    distance = np.linalg.norm(info["positions"][0] - info["positions"][1])
    if collision_model == "bullet":
        assert distance <= 2 * env.model.collision_radius + 1e-3
    else:
        assert distance < 2 * env.safety_radius


@pytest.mark.parametrize("penalty", [0.0, 25.0])
def test_collision_penalty_is_given_to_the_drones_that_collide(penalty):
    env, action = _head_on(n_drones=3, collision_penalty=penalty)
    for _ in range(60):
        _, _, terminated, _, info = env.step(action)
        if terminated:
            break
    assert terminated
    np.testing.assert_array_equal(info["reward_collision"], [-penalty, -penalty, 0.0])


def test_collision_removes_the_drones_in_remove_mode():
    env, action = _head_on(n_drones=3, collision_mode="remove")
    for step in range(60):
        obs, _, terminated, _, info = env.step(action)
        if not info["alive"][0]:
            break
    assert not terminated and info["alive"].tolist() == [False, False, True]
    assert np.all(obs.reshape(3, -1)[:2] == 0) and np.any(obs.reshape(3, -1)[2] != 0)
    _, reward, _, _, info = env.step(action)
    assert info["reward_vector"][:2].tolist() == [0.0, 0.0] and not info["collided"].any()


def test_drones_further_apart_than_the_safety_distance_never_collide():
    env = MultiQuadNavEnv(n_drones=2, arena_half_width=3.0)
    env.reset(seed=0, options=dict(starts=[[-1.0, -0.15, 1.0], [-1.0, 0.15, 1.0]]))  # 0.3 m > 2 x 0.1 m
    infos = _fly(env, [1.0, 0.0, 0.0, 1.0, 0.0, 0.0], 60)
    assert not any(info["collided"].any() for info in infos)


@pytest.mark.parametrize("penalty", [0.0, 1.0, 2.5])
def test_proximity_penalty_is_the_depth_in_the_proximity_zone(penalty):
    # Drones 0 and 1 are 0.35 m apart: 0.15 m into the 0.2 m zone that starts at 2 x 0.1 m, i.e. depth 0.25.
    env = MultiQuadNavEnv(n_drones=3, arena_half_width=3.0, proximity_penalty=penalty)
    starts = [[0.0, 0.0, 1.0], [0.35, 0.0, 1.0], [2.0, 2.0, 1.0]]
    env.reset(seed=0, options=dict(starts=starts, targets=starts))
    info = env.step(np.zeros(9, dtype=np.float32))[4]
    np.testing.assert_allclose(info["reward_proximity"], [-0.25 * penalty, -0.25 * penalty, 0.0], atol=2e-3)
    assert not info["collided"].any()


def test_proximity_horizon_penalizes_the_closest_approach_ahead():
    # Two drones fly head-on at 1 m/s each along x, drone 2 hovers far off. The depth is taken at the least distance
    # over the next 0.6 s at the current velocities, here found on a fine time grid.
    horizon, starts = 0.6, [[-1.0, 0.0, 1.0], [1.0, 0.05, 1.0], [2.0, 2.0, 1.0]]
    env = MultiQuadNavEnv(n_drones=3, arena_half_width=3.0, proximity_horizon=horizon)
    now = MultiQuadNavEnv(n_drones=3, arena_half_width=3.0)
    for e in (env, now):
        e.reset(seed=0, options=dict(starts=starts, targets=[starts[1], starts[0], starts[2]]))
    action = np.array([1, 0, 0, -1, 0, 0, 0, 0, 0], dtype=np.float32)
    for step in range(25):
        info, info_now = env.step(action)[4], now.step(action)[4]
        times = np.linspace(0.0, horizon, 6001)[:, None]
        offset, closing = env.positions[1] - env.positions[0], env.velocities[1] - env.velocities[0]
        least = np.linalg.norm(offset + closing * times, axis=1).min()
        depth = np.clip(1.0 - (least - 0.2) / 0.2, 0.0, 1.0)
        np.testing.assert_allclose(info["reward_proximity"], [-depth, -depth, 0.0], atol=1e-3)
        np.testing.assert_allclose(info["reward_progress"], info_now["reward_progress"])
    # After 25 steps (0.83 s) they are about 1 m apart and closing at 2 m/s: deep inside the predicted zone while the
    # current distance is still far outside it.
    assert info["reward_proximity"][0] < -0.9 and info_now["reward_proximity"][0] == 0.0


def test_swap_probability_mirrors_the_starts_through_the_arena_centre():
    default, never, always = (MultiQuadNavEnv(n_drones=4, swap_probability=p) for p in (0.0, 0.0, 1.0))
    for seed in range(5):
        for env in (default, never, always):
            env.reset(seed=seed)
        np.testing.assert_array_equal(never.targets, default.targets)  # p = 0 draws as before
        np.testing.assert_array_equal(always.starts, default.starts)
        centre = np.array([0.0, 0.0, 1.0])  # the middle of the box starts are drawn in (z from 0.5 to 1.5)
        np.testing.assert_allclose(always.targets, 2 * centre - always.starts)
    half = MultiQuadNavEnv(n_drones=4, swap_probability=0.5)
    mirrored = 0
    for seed in range(200):
        half.reset(seed=seed)
        mirrored += np.allclose(half.targets, 2 * centre - half.starts)
    assert 70 < mirrored < 130


def test_collision_margin_trains_as_larger_spheres_and_is_off_in_evaluation():
    """A margin m counts collisions, the proximity zone and the start separation from 2 safety_radius + m: the
    episodes of safety_radius r + m / 2, with the default radius kept; a head-on pair collides sooner with it."""
    head_on = np.array([1.0, 0, 0, -1.0, 0, 0], dtype=np.float32)
    runs = {}
    for name, kwargs in [("plain", {}), ("margin", dict(collision_margin=0.1)), ("larger", dict(safety_radius=0.15))]:
        env = MultiQuadNavEnv(n_drones=2, collision_model="sphere", proximity_penalty=1.0, **kwargs)
        env.reset(seed=3, options=dict(starts=[[-0.6, 0.0, 1.0], [0.6, 0.0, 1.0]]))
        rewards = []
        for step in range(60):
            _, _, terminated, _, info = env.step(head_on)
            rewards.append(info["reward_vector"])
            if terminated:
                break
        assert terminated and info["collided"].all(), name
        runs[name] = (env, step, np.array(rewards))
    plain, margin, larger = runs["plain"], runs["margin"], runs["larger"]
    assert margin[0].safety_radius == 0.1 and margin[0].task.collision_distance == pytest.approx(0.3)
    assert margin[1] < plain[1]  # collided sooner: at 0.3 m, not 0.2
    assert margin[1] == larger[1]
    np.testing.assert_allclose(margin[2], larger[2], atol=1e-6)
    for seed in range(3):
        np.testing.assert_array_equal(margin[0].reset(seed=seed)[0], larger[0].reset(seed=seed)[0])


def test_drawn_starts_and_targets_are_clear_of_each_others_proximity_zone():
    env = MultiQuadNavEnv(n_drones=6, proximity_margin=0.3)
    for seed in range(20):
        env.reset(seed=seed)
        for points in (env.starts, env.targets):
            gaps = np.linalg.norm(points[:, None] - points[None], axis=-1)[np.triu_indices(6, k=1)]
            assert gaps.min() >= 2 * 0.1 + 0.3 + 0.1


def test_neighbor_observations_are_the_nearest_drones_relative_state():
    env = MultiQuadNavEnv(n_drones=3, observe_neighbors=2, arena_half_width=3.0)
    check_env(env, skip_render_check=True)
    starts = [[0.0, 0.0, 1.0], [0.6, 0.0, 1.0], [0.0, -1.2, 1.0]]
    obs, _ = env.reset(seed=0, options=dict(starts=starts))
    assert obs.shape == env.observation_space.shape == (3 * (15 + 12),)
    neighbors = obs.reshape(3, 27)[:, 15:].reshape(3, 2, 6)
    np.testing.assert_allclose(neighbors[0, :, :3], [[0.6, 0.0, 0.0], [0.0, -1.0, 0.0]], atol=1e-6)  # 1.2 m clips to 1
    np.testing.assert_allclose(neighbors[1, :, :3], [[-0.6, 0.0, 0.0], [-0.6, -1.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(neighbors[..., 3:], 0.0, atol=1e-6)  # all at rest
    np.testing.assert_array_equal(
        obs.reshape(3, 27)[:, :15],
        MultiQuadNavEnv(n_drones=3, arena_half_width=3.0).reset(seed=0, options=dict(starts=starts))[0].reshape(3, 15),
    )


def test_a_removed_neighbor_reads_as_far_away():
    env = MultiQuadNavEnv(n_drones=2, observe_neighbors=1, collision_mode="remove", join_steps=[0, 50])
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs.reshape(2, 21)[0, 15:], [1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    assert np.all(obs.reshape(2, 21)[1] == 0)


def test_neighbor_slots_beyond_the_fleet_read_as_absent():
    """observe_neighbors=3 with 2 drones: the other drone, then two slots far away and at rest."""
    env = MultiQuadNavEnv(n_drones=2, observe_neighbors=3, arena_half_width=3.0)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0, options=dict(starts=[[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]]))
    neighbors = obs.reshape(2, 15 + 18)[:, 15:].reshape(2, 3, 6)
    np.testing.assert_allclose(neighbors[0, 0], [0.5, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(neighbors[1, 0], [-0.5, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(neighbors[:, 1:], np.tile([1.0, 1.0, 1.0, 0.0, 0.0, 0.0], (2, 2, 1)))


def test_drones_join_during_the_episode():
    env = MultiQuadNavEnv(n_drones=2, join_steps=[0, 5])
    obs, info = env.reset(seed=0)
    assert info["alive"].tolist() == [True, False] and np.all(obs[15:] == 0)
    alive = [env.step(np.zeros(6, dtype=np.float32))[4]["alive"].tolist() for _ in range(6)]
    assert alive[3] == [True, False] and alive[4] == [True, True]
    # a drone that joins at its target is at its target from the step it joins
    env.reset(seed=0, options=dict(starts=[[0.0, 0.0, 1.0], [0.8, 0.0, 1.0]], targets=[[0.0, 0.0, 1.0], [0.8, 0.0, 1.0]]))
    at_target = [env.step(np.zeros(6, dtype=np.float32))[4]["at_target"].tolist() for _ in range(5)]
    assert at_target[3] == [True, False] and at_target[4] == [True, True]


def test_crash_on_the_ground_terminates():
    env = QuadHoverEnv()
    env.reset(seed=0, options=dict(starts=[[0.0, 0.0, 0.5]]))
    for _ in range(60):
        _, _, terminated, _, info = env.step(-np.ones(4, dtype=np.float32))
        if terminated:
            break
    assert terminated and info["crashed"][0] and info["reward_crash"][0] == -10.0


# ---------------------------------------------------------------------- robustness


def test_random_actions_ten_thousand_steps_at_fourteen_drones():
    env = MultiQuadNavEnv(n_drones=14, action_model="motor", wind="turbulence")
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(10_000):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs), obs
        assert np.isfinite(reward) and np.all(np.isfinite(info["reward_vector"]))
        if terminated or truncated:
            obs, _ = env.reset()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(n_drones=0), "n_drones must be a positive integer, got 0"),
        (dict(n_drones=-2), "n_drones must be a positive integer"),
        (dict(physics_hz=100, control_hz=30), "physics_hz=100 must be a multiple of control_hz=30"),
        (dict(action_model="rpm"), r"Unknown action_model 'rpm': expected one of \('motor', 'direction'\)"),
        (dict(wind="storm"), r"Unknown wind 'storm': expected one of \('none', 'constant', 'gusts', 'turbulence'\)"),
        (dict(collision_mode="bounce"), r"Unknown collision_mode 'bounce'"),
        (dict(wind_strength=-1.0), "wind_strength must be a finite number >= 0"),
        (dict(join_steps=[0]), "join_steps must give 2 step numbers"),
        (dict(n_drones=40, arena_half_width=0.4), "Cannot place 40 drones"),
        (dict(proximity_penalty=-1.0), "proximity_penalty must be a finite number >= 0, got -1.0"),
        (dict(collision_penalty=float("nan")), "collision_penalty must be a finite number >= 0, got nan"),
        (dict(proximity_horizon=-0.5), "proximity_horizon must be a finite number >= 0, got -0.5"),
        (dict(swap_probability=1.5), r"swap_probability must be a probability in \[0, 1\], got 1.5"),
        (dict(collision_margin=-0.1), "collision_margin must be a finite number >= 0, got -0.1"),
        (dict(proximity_margin=0.0), "proximity_margin must be > 0 when proximity_penalty > 0"),
        (dict(observe_neighbors=-1), r"observe_neighbors must be an integer >= 0, got -1"),
        (dict(observe_neighbors=1.5), r"observe_neighbors must be an integer >= 0, got 1.5"),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        env = MultiQuadNavEnv(**{"n_drones": 2, **kwargs})
        env.reset(seed=0)


def test_bad_actions():
    env = MultiQuadNavEnv(n_drones=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action contains NaN"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"action has shape \(4,\), expected \(6,\)"):
        env.step(np.zeros(4))
    with pytest.raises(ValueError, match=r"options\['starts'\] must be 2 finite positions"):
        env.reset(options=dict(starts=[[0, 0, 1]]))


# ---------------------------------------------------------------------- rendering


def test_rgb_array_render_and_trajectory_plot(tmp_path):
    import matplotlib.image

    env = MultiQuadNavEnv(n_drones=3, render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=0)
    positions = [env.positions.copy()]
    for _ in range(20):
        env.step(env.action_space.sample())
        positions.append(env.positions.copy())
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 5
    png = plot_trajectories(np.stack(positions), tmp_path / "paths.png", targets=env.targets, collisions=[(10, 0, 1)])
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 100 and image.shape[1] > 100 and image[..., :3].std() > 0.01


def test_rotation_matrices_match_bullet():
    import pybullet as p

    from quad_envs.controllers import rotation_matrices

    rng = np.random.default_rng(0)
    quaternions = rng.normal(size=(20, 4))
    quaternions /= np.linalg.norm(quaternions, axis=1, keepdims=True)
    expected = np.array([np.reshape(p.getMatrixFromQuaternion(q.tolist()), (3, 3)) for q in quaternions])
    np.testing.assert_allclose(rotation_matrices(quaternions), expected, atol=1e-12)


def test_potential_field_fleet_reaches_its_targets_without_collisions():
    """The scripted reference flies 4 drones to their targets; without its push, straight flights collide."""
    from sb3_multicritic.common.evaluation import evaluate

    env = MultiQuadNavEnv(n_drones=4)
    scripted = evaluate(PotentialFieldPolicy(env), env, 20, seed=500_000)
    straight = evaluate(PotentialFieldPolicy(env, gain=0.0), env, 20, seed=500_000)
    assert scripted["collision_rate"] == 0.0 and scripted["at_target_rate"] >= 0.95
    assert straight["collision_rate"] >= 0.15
    with pytest.raises(ValueError, match="action_model='direction'"):
        PotentialFieldPolicy(MultiQuadNavEnv(n_drones=2, action_model="motor"))
    env.close()
