"""The batched backend: Bullet's integrator reproduced, the same task as the Bullet env, the VecEnv adapter's contract."""

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
import torch as th
from gymnasium.vector import AutoresetMode
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

from quad_envs import ACTION_MODELS, WIND_MODES, QuadrotorModel
from quad_envs.batched_physics import BatchedPhysics
from quad_envs.bullet import BulletFleet
from quad_envs.fleet_task import PARKED_ROW
from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.common.vec_env import GymnasiumVecEnv
from sb3_multicritic.common.vec_env_checker import check_vec_env

NAV = "quad_envs/MultiQuadNav-v0"
MODEL = QuadrotorModel()


def make_batched(env_id=NAV, num_envs=2, **kwargs):
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def _actions(action_model, n_drones, rng):
    if action_model == "motor":  # rotor commands near hover
        return (MODEL.hover_command + rng.normal(0.0, 0.02, 4 * n_drones)).astype(np.float32)
    return rng.uniform(-1.0, 1.0, 3 * n_drones).astype(np.float32)


def _compare(steps, seed=3, **kwargs):
    """Env 1 of a batch of 2 (seed s) against the Bullet env (seed s + 1), the same actions: largest differences."""
    kwargs.setdefault("collision_model", "sphere")
    bullet = gym.make(NAV, **kwargs).unwrapped
    batched = make_batched(**kwargs)
    obs_b, _ = bullet.reset(seed=seed + 1)
    obs_v, _ = batched.reset(seed=seed)
    np.testing.assert_array_equal(obs_b, obs_v[1])
    rng = np.random.default_rng(0)
    obs_error = reward_error = 0.0
    for t in range(steps):
        action = _actions(bullet.action_model, bullet.n_drones, rng)
        obs_b, _, terminated, truncated, info_b = bullet.step(action)
        obs_v, _, terminated_v, truncated_v, info_v = batched.step(np.stack([action, action]))
        final_obs = info_v["final_obs"][1] if terminated_v[1] or truncated_v[1] else obs_v[1]
        final = info_v["final_info"] if terminated_v[1] or truncated_v[1] else info_v
        obs_error = max(obs_error, np.abs(obs_b - final_obs).max())
        reward_error = max(reward_error, np.abs(info_b["reward_vector"] - final["reward_vector"][1]).max())
        for key in ("collided", "crashed", "alive"):
            np.testing.assert_array_equal(info_b[key], final[key][1], err_msg=f"{key} at step {t}")
        assert (terminated, truncated) == (terminated_v[1], truncated_v[1]), f"episode end at step {t}"
        if terminated or truncated:
            break
    bullet.close()
    return obs_error, reward_error


# ---------------------------------------------------------------------- the integrator


def test_free_flight_integrates_as_bullet():
    """A spinning, moving body under a body-frame torque: the batched integrator against Bullet itself."""
    fleet = BulletFleet(1, MODEL, 240)
    p.setGravity(0.0, 0.0, -MODEL.gravity, physicsClientId=fleet.client)
    fleet.place(0, np.array([0.0, 0.0, 10.0]))  # far from the ground: no contact
    p.resetBaseVelocity(fleet.bodies[0], (0.3, -0.2, 0.1), (1.0, -0.5, 2.0), physicsClientId=fleet.client)
    state = np.tile(PARKED_ROW, (1, 1, 1))
    state[0, 0, :3], state[0, 0, 7:10], state[0, 0, 10:13] = [0.0, 0.0, 10.0], [0.3, -0.2, 0.1], [1.0, -0.5, 2.0]
    rotor = np.array([[[0.05, 0.07, 0.06, 0.065]]])  # unequal rotors: a torque about every axis
    physics = BatchedPhysics(MODEL, 240, drag_coefficient=0.0)
    for _ in range(30):
        thrust, torque = MODEL.wrench(rotor[0])
        for _ in range(8):
            fleet.apply([0], [[0.0, 0.0, thrust[0]]], torque.tolist())
            fleet.step()
        physics.advance_motor(state, np.ones((1, 1), dtype=bool), rotor, np.zeros((1, 1, 3)), 8)
    reference = fleet.states([0])[0]
    fleet.close()
    assert np.linalg.norm(reference[10:13]) > 10.0  # it spun up: the gyroscopic and torque terms matter
    ours = state[0, 0]
    np.testing.assert_allclose(np.delete(ours, range(3, 7)), np.delete(reference, range(3, 7)), rtol=0, atol=1e-9)
    # q and -q are one rotation (Bullet reads the quaternion back from the body's rotation matrix): compare q q^T.
    np.testing.assert_allclose(np.outer(ours[3:7], ours[3:7]), np.outer(reference[3:7], reference[3:7]), rtol=0, atol=1e-9)


@pytest.mark.parametrize("action_model", ["motor", "direction"])
def test_each_drone_of_a_batch_moves_as_it_would_alone(action_model):
    """The vectorized integrator's blocks of drones (37 drones: three blocks, the last padded): every flying drone
    ends where it ends integrated alone, and a drone that does not fly keeps its state bit for bit."""
    from quad_envs.controllers import VelocityController

    rng = np.random.default_rng(0)
    m = 37
    state = np.tile(PARKED_ROW, (1, m, 1))
    state[0, :, :3] = rng.uniform(-1.0, 1.0, (m, 3)) + [0.0, 0.0, 2.0]
    quaternion = rng.normal(size=(m, 4)) * [0.2, 0.2, 0.5, 1.0]
    state[0, :, 3:7] = quaternion / np.linalg.norm(quaternion, axis=1, keepdims=True)
    state[0, :, 7:10], state[0, :, 10:13] = rng.normal(size=(m, 3)), rng.normal(size=(m, 3)) * 5.0
    alive = rng.random((1, m)) < 0.7
    wind = rng.normal(size=(1, m, 3))
    physics = BatchedPhysics(MODEL, 240, drag_coefficient=0.03)

    def advance(state, alive, wind, rows):
        if action_model == "motor":
            rotor = MODEL.weight / 4 * (1.0 + 0.2 * rng_rotor.normal(size=(1, len(rows), 4)))
            physics.advance_motor(state, alive, rotor, wind, 8)
            return rotor
        controller = VelocityController(MODEL, len(rows), max_speed=1.0)
        controller.reset(state[0, :, :3], np.arange(len(rows)))
        controller.plan(commands[rows], 1.0 / 30, state[0, :, :3], state[0, :, 7:10])
        return physics.advance_direction(state, alive, controller, wind, 8)

    commands = rng.uniform(-1.0, 1.0, (m, 3))
    together = state.copy()
    rng_rotor = np.random.default_rng(1)
    rotor = advance(together, alive, wind, np.arange(m))
    assert np.array_equal(together[~alive], state[~alive])
    assert np.abs(together[alive] - state[alive]).max() > 1e-3  # the others moved
    for i in np.flatnonzero(alive[0]):
        alone = state[:, i : i + 1].copy()
        if action_model == "motor":
            physics.advance_motor(alone, alive[:, i : i + 1], rotor[:, i : i + 1], wind[:, i : i + 1], 8)
        else:
            alone_rotor = advance(alone, alive[:, i : i + 1], wind[:, i : i + 1], np.array([i]))
            np.testing.assert_allclose(alone_rotor[0, 0], rotor[0, i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(alone[0, 0], together[0, i], rtol=0, atol=1e-12)


def test_free_fall_and_hover():
    physics = BatchedPhysics(MODEL, 240, drag_coefficient=0.0)
    state = np.tile(PARKED_ROW, (1, 2, 1))
    state[0, :, 2] = 10.0
    rotor = np.array([[[0.0] * 4, [MODEL.weight / 4] * 4]])  # drone 0 falls, drone 1 hovers
    for _ in range(30):  # 1 s
        physics.advance_motor(state, np.ones((1, 2), dtype=bool), rotor, np.zeros((1, 2, 3)), 8)
    n, dt = 240, 1.0 / 240  # semi-implicit Euler: v_k = -g k dt, z drops by g dt^2 n (n + 1) / 2
    assert state[0, 0, 9] == pytest.approx(-MODEL.gravity, rel=1e-12)
    assert state[0, 0, 2] == pytest.approx(10.0 - MODEL.gravity * dt * dt * n * (n + 1) / 2, rel=1e-12)
    np.testing.assert_allclose(state[0, 1, :3], [0.0, 0.0, 10.0], atol=1e-12)


# ---------------------------------------------------------------------- the same task as the Bullet env


@pytest.mark.parametrize("action_model", ACTION_MODELS)
@pytest.mark.parametrize("wind", WIND_MODES)
def test_agrees_with_bullet(action_model, wind):
    obs_error, reward_error = _compare(
        30, n_drones=3, action_model=action_model, wind=wind, wind_strength=1.0, drag_coefficient=0.03
    )
    assert obs_error <= 1e-5 and reward_error <= 1e-4  # the bar: 2e-3 and 1e-2


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(collision_mode="remove", n_drones=4, observe_neighbors=2, proximity_horizon=0.5, collision_margin=0.1),
        dict(join_steps=[0, 5, 12], n_drones=3, swap_probability=1.0),
        dict(n_drones=14, observe_neighbors=3, wind="turbulence"),
        dict(n_drones=5, join_window=(0.1, 0.8), absence_seconds=(0.2, 0.5), service_seconds=(0.2, 0.5), hold_seconds=0.3),
    ],
    ids=["remove-neighbors", "join", "fourteen", "dynamic"],
)
def test_agrees_with_bullet_on_the_task_options(kwargs):
    obs_error, reward_error = _compare(60, **kwargs)
    assert obs_error <= 1e-5 and reward_error <= 1e-4


def test_same_events_as_bullet_on_scripted_encounters():
    starts = np.array([[-0.5, 0.0, 1.0], [0.5, 0.0, 1.0]])
    head_on = np.array([1.0, 0, 0, -1.0, 0, 0], dtype=np.float32)
    for name, action, expect in [
        ("head-on", head_on, (True, False)),
        ("ground", np.array([0, 0, -1.0, 0, 0, 0], dtype=np.float32), (False, True)),
        ("wall", np.array([0, 1.0, 0, 0, 1.0, 0], dtype=np.float32), (False, True)),
    ]:
        bullet = gym.make(NAV, n_drones=2, collision_model="sphere").unwrapped
        batched = make_batched(n_drones=2)
        bullet.reset(seed=0, options=dict(starts=starts))
        batched.reset(seed=0, options=dict(starts=starts))
        for t in range(200):
            _, _, terminated, _, info = bullet.step(action)
            _, _, terminated_v, _, info_v = batched.step(np.stack([action, action]))
            assert terminated == terminated_v[0], f"{name}: the episode ends at another step ({t})"
            if terminated:
                break
        assert terminated, name
        final = info_v["final_info"]
        assert (info["collided"].any(), info["crashed"].any()) == expect, name
        for key in ("collided", "crashed"):
            np.testing.assert_array_equal(info[key], final[key][0], err_msg=name)
        bullet.close()


def test_hover_env_batched():
    bullet = gym.make("quad_envs/QuadHover-v0", n_drones=2, collision_model="sphere").unwrapped
    batched = make_batched("quad_envs/QuadHover-v0", num_envs=3, n_drones=2)
    bullet.reset(seed=7)
    obs, _ = batched.reset(seed=7)
    assert obs.shape == (3, 30) and batched.single_action_space.shape == (8,)
    action = np.full(8, MODEL.hover_command, dtype=np.float32)
    for _ in range(30):
        obs_b, _, _, _, info = bullet.step(action)
        obs, reward, *_, info_v = batched.step(np.tile(action, (3, 1)))
    np.testing.assert_allclose(obs[0], obs_b, atol=1e-6)
    np.testing.assert_allclose(info_v["reward_vector"][0], info["reward_vector"], atol=1e-5)
    np.testing.assert_allclose(reward, info_v["reward_vector"].sum(axis=1), rtol=1e-6)


def test_reset_options_for_every_env_or_each():
    env = make_batched(num_envs=3, n_drones=2)
    starts = np.array([[-0.5, 0.0, 1.0], [0.5, 0.0, 1.0]])
    env.reset(seed=0, options=dict(starts=starts))
    np.testing.assert_array_equal(env.positions, np.broadcast_to(starts, (3, 2, 3)))
    each = np.stack([starts + [0.0, 0.1 * e, 0.0] for e in range(3)])
    env.reset(seed=0, options=dict(targets=each))
    np.testing.assert_array_equal(env.targets, each)
    assert env.n_drones == 2 and env.positions.shape == (3, 2, 3)


def test_bad_settings_name_the_argument():
    with pytest.raises(ValueError, match="num_envs must be a positive integer, got 0"):
        make_batched(num_envs=0)
    with pytest.raises(ValueError, match=r"collision_model='both' needs Bullet's contacts"):
        make_batched(collision_model="both")
    with pytest.raises(ValueError, match=r"render_mode='rgb_array': the batched env does not render"):
        make_batched(render_mode="rgb_array")
    with pytest.raises(ValueError, match="n_drones must be a positive integer"):
        make_batched(n_drones=0)
    env = make_batched(num_envs=2, n_drones=2)
    with pytest.raises(
        ValueError, match=r"options\['starts'\] must be 2 finite positions of shape \(2, 3\) or \(2, 2, 3\), got \(3, 3\)"
    ):
        env.reset(options=dict(starts=np.zeros((3, 3))))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action has shape \(2, 5\), expected \(2, 6\)"):
        env.step(np.zeros((2, 5)))


# ---------------------------------------------------------------------- the SB3 adapter


def test_adapter_keeps_the_vec_env_contract():
    check_vec_env(GymnasiumVecEnv(make_batched(num_envs=3, n_drones=2, episode_seconds=1.0)), steps=70)
    check_vec_env(
        make_vec_env(NAV, n_envs=2, env_kwargs=dict(n_drones=2, episode_seconds=1.0)), steps=40
    )  # the checker's reference


def test_adapter_equals_dummy_vec_env_over_bullet():
    kwargs = dict(n_drones=2, collision_model="sphere", episode_seconds=1.0, wind="gusts")
    adapter = GymnasiumVecEnv(make_batched(num_envs=3, **kwargs))
    dummy = make_vec_env(NAV, n_envs=3, env_kwargs=kwargs)
    adapter.seed(7)
    dummy.seed(7)
    np.testing.assert_array_equal(adapter.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(65):
        action = rng.uniform(-1, 1, (3, 6)).astype(np.float32)
        obs, rewards, dones, infos = adapter.step(action)
        obs_d, rewards_d, dones_d, infos_d = dummy.step(action)
        np.testing.assert_allclose(obs, obs_d, atol=1e-6)
        np.testing.assert_allclose(rewards, rewards_d, atol=1e-5)
        np.testing.assert_array_equal(dones, dones_d)
        for info, info_d in zip(infos, infos_d):
            np.testing.assert_allclose(info["reward_vector"], info_d["reward_vector"], atol=1e-5)
            assert info["TimeLimit.truncated"] == info_d["TimeLimit.truncated"]
            assert ("is_success" in info) == ("is_success" in info_d)
            if "episode" in info_d:
                ended += 1
                assert info["episode"]["r"] == pytest.approx(info_d["episode"]["r"], abs=1e-4)
                assert info["episode"]["l"] == info_d["episode"]["l"]
                np.testing.assert_allclose(info["terminal_observation"], info_d["terminal_observation"], atol=1e-6)
                assert info["episode_vector"]["r"].sum() == pytest.approx(info_d["episode"]["r"], abs=1e-4)
    assert ended == 6  # two episodes of 30 steps in each of the 3 envs


def test_adapter_step_arrays_equal_the_per_env_infos():
    """The arrays a trainer reads in one piece hold what the per-env dicts hold, the final rows at episode ends."""
    adapter = GymnasiumVecEnv(
        make_batched(num_envs=4, n_drones=3, collision_mode="remove", action_model="motor", episode_seconds=1.0)
    )
    adapter.seed(3)
    adapter.reset()
    rng, ended, removed = np.random.default_rng(0), 0, 0
    for _ in range(70):
        actions = np.stack([_actions("motor", 3, rng) for _ in range(4)])
        actions[:2, :4] = -1.0  # drone 0 of envs 0 and 1 falls: removed at the ground
        _, _, dones, infos = adapter.step(actions)
        assert adapter.step_infos is infos
        np.testing.assert_array_equal(
            adapter.step_arrays["reward_vector"], np.stack([info["reward_vector"] for info in infos])
        )
        np.testing.assert_array_equal(adapter.step_arrays["alive"], np.stack([info["alive"] for info in infos]))
        for i in np.flatnonzero(dones):
            np.testing.assert_array_equal(adapter.reset_arrays["alive"][i], adapter.reset_infos[i]["alive"])
        ended += dones.sum()
        removed += (~adapter.step_arrays["alive"]).sum()
    assert ended >= 8 and removed > 0


def test_adapter_with_chosen_info_keys_gives_those_and_sb3_s_own():
    """Per-env dicts of the chosen keys only: the same episodes, terminal observations and arrays as with all keys."""

    def adapter(info_keys=None):
        venv = make_batched(num_envs=3, n_drones=2, action_model="motor", episode_seconds=0.5)
        return GymnasiumVecEnv(venv, info_keys=info_keys)

    full, lean = adapter(), adapter(["is_success"])
    check_vec_env(adapter(["is_success"]), steps=40)
    for venv in (full, lean):
        venv.seed(2)
        venv.reset()
    assert all(set(info) <= {"is_success"} for info in lean.reset_infos)
    rng, ended = np.random.default_rng(0), 0
    for _ in range(40):
        actions = np.stack([_actions("motor", 2, rng) for _ in range(3)])
        _, _, dones, infos = full.step(actions)
        _, _, dones_lean, infos_lean = lean.step(actions)
        np.testing.assert_array_equal(dones, dones_lean)
        for key in ("reward_vector", "alive"):
            np.testing.assert_array_equal(full.step_arrays[key], lean.step_arrays[key])
        sb3_keys = {"is_success", "TimeLimit.truncated", "episode", "episode_vector", "terminal_observation"}
        for info, info_lean in zip(infos, infos_lean):
            assert set(info_lean) == set(info) & sb3_keys and len(info) > len(info_lean) + 10
            for key in set(info_lean) - {"episode", "episode_vector", "terminal_observation"}:
                assert info_lean[key] == info[key]
            if "episode" in info:
                ended += 1
                assert info_lean["episode"]["r"] == info["episode"]["r"] and info_lean["episode"]["l"] == info["episode"]["l"]
                np.testing.assert_array_equal(info_lean["episode_vector"]["r"], info["episode_vector"]["r"])
                np.testing.assert_array_equal(info_lean["terminal_observation"], info["terminal_observation"])
    assert ended >= 6
    with pytest.raises(ValueError, match="info_keys must be None"):
        GymnasiumVecEnv(make_batched(num_envs=2, n_drones=2), info_keys="is_success")


class InfoCopies(VecEnvWrapper):
    """Replaces the infos by copies: the trainer must then read the per-env dicts."""

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        return obs, rewards, dones, [dict(info) for info in infos]


@pytest.mark.parametrize("critic", ["single", "multi"])
def test_training_on_the_step_arrays_equals_training_on_the_per_env_infos(critic, monkeypatch):
    read = {True: 0, False: 0}
    step_arrays = MultiCriticPPO._step_arrays

    def counted(self, *args):
        arrays = step_arrays(self, *args)
        read[bool(arrays) and "alive" in arrays and "reward_vector" in arrays] += 1
        return arrays

    monkeypatch.setattr(MultiCriticPPO, "_step_arrays", counted)

    def train(wrap):  # random rotor commands: drones fall and are removed, the alive masks matter
        venv = GymnasiumVecEnv(
            make_batched(num_envs=4, n_drones=3, collision_mode="remove", action_model="motor", episode_seconds=1.0)
        )
        model = MultiCriticPPO(
            "MlpPolicy", InfoCopies(venv) if wrap else venv, critic=critic, n_steps=40, batch_size=80, n_epochs=2, seed=0
        )
        model.learn(320)
        return model

    fast = train(False)
    assert read == {True: 80, False: 0} and not fast.rollout_buffer.all_alive
    slow = train(True)
    assert read == {True: 80, False: 80}
    for a, b in zip(fast.policy.parameters(), slow.policy.parameters(), strict=True):
        th.testing.assert_close(a, b, atol=0, rtol=0)
    np.testing.assert_array_equal(np.stack(fast.ep_vector_buffer), np.stack(slow.ep_vector_buffer))


@pytest.mark.parametrize("algo", ["PPO", "multi"])
def test_training_with_chosen_info_keys_equals_training_with_all(algo):
    def train(info_keys):
        venv = GymnasiumVecEnv(
            make_batched(num_envs=4, n_drones=3, collision_mode="remove", action_model="motor", episode_seconds=1.0),
            info_keys=info_keys,
        )
        settings = dict(n_steps=40, batch_size=80, n_epochs=2, seed=0)
        model = PPO("MlpPolicy", venv, **settings) if algo == "PPO" else MultiCriticPPO("MlpPolicy", venv, **settings)
        model.learn(320)
        return model

    full, lean = train(None), train(["is_success"])
    for a, b in zip(full.policy.parameters(), lean.policy.parameters(), strict=True):
        th.testing.assert_close(a, b, atol=0, rtol=0)
    assert [info["r"] for info in full.ep_info_buffer] == [info["r"] for info in lean.ep_info_buffer]


def test_adapter_reaches_the_envs_state_and_the_expert():
    adapter = GymnasiumVecEnv(make_batched(num_envs=3, n_drones=2))
    adapter.reset()
    positions = adapter.get_attr("positions")
    assert len(positions) == 3 and positions[0].shape == (2, 3)
    assert adapter.get_attr("n_drones", indices=[1]) == [2]
    assert adapter.get_attr("observation_space")[0].shape == (30,)
    experts = adapter.env_method("scripted_action", indices=[0, 2])
    assert len(experts) == 2 and experts[0].shape == (6,)
    assert adapter.has_attr("reward_space") and not adapter.has_attr("no_such_thing")


def test_adapter_refuses_next_step_autoreset():
    with pytest.raises(ValueError, match="same-step autoreset mode"):
        GymnasiumVecEnv(gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="sync"))
    sync = gym.make_vec(
        "CartPole-v1", num_envs=2, vectorization_mode="sync", vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}
    )
    check_vec_env(GymnasiumVecEnv(sync), steps=60)


@pytest.mark.parametrize("critic", ["single", "multi"])
def test_trains_on_the_batched_env_with_vec_normalize(critic):
    venv = VecNormalize(GymnasiumVecEnv(make_batched(num_envs=8, n_drones=2, episode_seconds=1.0)), norm_reward=False)
    model = MultiCriticPPO("MlpPolicy", venv, critic=critic, n_steps=32, batch_size=128, n_epochs=2, seed=0)
    assert model.n_critics == 2 and model.critic == critic
    model.learn(512)
    assert model.num_timesteps == 512 and len(model.ep_info_buffer) > 0


def test_make_vec_env_from_id():
    from sb3_multicritic.common.vec_env import make_vec_env_from_id

    batched = make_vec_env_from_id(NAV, 3, seed=5, env_kwargs=dict(n_drones=2), vectorization_mode="vector_entry_point")
    dummy = make_vec_env_from_id(NAV, 3, seed=5, env_kwargs=dict(n_drones=2, collision_model="sphere"))
    assert isinstance(batched, GymnasiumVecEnv)
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    with pytest.raises(ValueError, match="Unknown vectorization_mode 'async'"):
        make_vec_env_from_id(NAV, 2, vectorization_mode="async")
    with pytest.raises(ValueError, match="quad_envs/Arm-v0 has no vector entry point"):
        make_vec_env_from_id("quad_envs/Arm-v0", 2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="n_envs must be a positive integer, got 0"):
        make_vec_env_from_id(NAV, 0)
    lean = make_vec_env_from_id(NAV, 2, env_kwargs=dict(n_drones=2), vectorization_mode="vector_entry_point", info_keys=[])
    assert lean.info_keys == frozenset() and lean.reset() is not None and lean.reset_infos == [{}, {}]
    with pytest.raises(ValueError, match="vectorization_mode='sync' .* takes none"):
        make_vec_env_from_id(NAV, 2, info_keys=["is_success"])


@pytest.mark.parametrize("mode", ["sync", "vector_entry_point"])
def test_make_vec_env_from_id_imports_the_id_s_package(mode):
    """A fresh process that never imported quad_envs: the id's namespace names the package to import."""
    import subprocess
    import sys

    code = (
        "from sb3_multicritic.common.vec_env import make_vec_env_from_id; "
        f"print(type(make_vec_env_from_id('quad_envs/MultiQuadNav-v0', 1, 0, dict(n_drones=1), {mode!r})).__name__)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split()[-1] == ("DummyVecEnv" if mode == "sync" else "GymnasiumVecEnv")


def test_compiled_start_sampler_draws_as_numpy_one_candidate_at_a_time():
    from quad_envs.navigation_task import draw_separated

    def reference(rng, n, low, high, separation):
        points = np.empty((0, 3))
        while len(points) < n:
            candidate = rng.uniform(low, high)
            if len(points) == 0 or np.min(np.linalg.norm(points - candidate, axis=1)) >= separation:
                points = np.vstack([points, candidate])
        return points

    low, high = np.array([-1.2, -1.2, 0.5]), np.array([1.2, 1.2, 1.5])
    for seed in range(40):
        n = (2, 4, 7, 14)[seed % 4]
        ours, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
        np.testing.assert_array_equal(draw_separated(ours, n, low, high, 0.5), reference(theirs, n, low, high, 0.5))
        assert ours.random() == theirs.random()  # and the generator is left where numpy leaves it
        two_sets = draw_separated(ours, n, low, high, 0.5, sets=2)  # one block for both, as two draws one by one
        np.testing.assert_array_equal(two_sets[0], reference(theirs, n, low, high, 0.5))
        np.testing.assert_array_equal(two_sets[1], reference(theirs, n, low, high, 0.5))
        assert ours.random() == theirs.random()


def test_compiled_state_rows_equal_their_numpy_reference():
    from quad_envs.model import QuadrotorModel
    from quad_envs.task_kernels import state_rows

    rng, model = np.random.default_rng(4), QuadrotorModel()
    E, n = 30, 3
    state, wind = rng.normal(size=(E, n, 13)), rng.normal(size=(E, n, 3))
    alive, distance = rng.random((E, n)) < 0.7, rng.uniform(0.0, 0.3, (E, n))
    thrust = rng.normal(0.1, 0.1, (E, n, 4))
    thrust[0, 0] = np.nan, -0.0, np.inf, 0.0
    rows = np.array([0, 7, 3, 29])
    out = (
        np.zeros((E, n), bool),
        np.full((E, n), -1.0),
        np.zeros((E, n), bool),
        np.full((E, n, 3), -1.0),
        np.full((E, n, 4), -1.0),
        np.full((E, n, 3), -1.0),
    )
    state_rows(rows, state, alive, distance, thrust, wind, 0.15, model.kf, out)
    others = np.setdiff1d(np.arange(E), rows)
    for array in out:  # the other rows untouched
        assert np.all(array[others] == array.dtype.type(0 if array.dtype == bool else -1))
    out = tuple(array[rows] for array in out)
    expected = (
        alive[rows],
        distance[rows],
        alive[rows] & (distance[rows] < 0.15),
        state[rows, :, 0:3],
        model.rpm(thrust[rows]),  # the numpy formula, bit for bit
        wind[rows],
    )
    for ours, theirs in zip(out, expected):
        np.testing.assert_array_equal(ours, theirs)
    np.testing.assert_array_equal(out[4][0, 0], [np.nan, 0.0, np.inf, 0.0])


def test_compiled_step_outcome_equals_its_numpy_reference():
    from quad_envs.task_kernels import step_outcome

    rng = np.random.default_rng(3)
    E, n = 200, 5
    alive, collided, crashed = rng.random((3, E, n)) < np.array([0.8, 0.05, 0.05])[:, None, None]
    alive[:10] = False  # envs with no drone left
    distance = rng.uniform(0.0, 0.3, (E, n))
    had_event, success = np.empty(E, bool), np.empty(E, bool)
    step_outcome(alive, distance, collided, crashed, 0.15, had_event, success)
    expected_at_target = alive & (distance < 0.15)
    np.testing.assert_array_equal(had_event, (collided | crashed).any(axis=1))
    expected = (expected_at_target | ~alive).all(axis=1) & ~collided.any(axis=1) & alive.any(axis=1)
    np.testing.assert_array_equal(success, expected)
    assert 0 < expected.sum() < E  # both outcomes occur


@pytest.mark.parametrize("horizon", [0.0, 0.6])
def test_compiled_navigation_rewards_equal_their_numpy_reference(horizon):
    """The reward terms of a step against the formulas written with numpy, on a fleet with a removed drone."""
    env = make_batched(num_envs=3, n_drones=5, collision_mode="remove", proximity_horizon=horizon, proximity_penalty=2.0)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        _, _, _, _, info = env.step(rng.uniform(-1, 1, (3, 15)).astype(np.float32))
    task = env.unwrapped.task
    previous = task.distance.copy()
    for e, (i, j, gap) in enumerate([(0, 1, 0.3), (2, 3, 0.25), (0, 4, 0.35)]):  # pairs inside the proximity zone
        task.state[e, j, 0:3] = task.state[e, i, 0:3] + [gap, 0.0, 0.0]
        task.alive[e, [i, j]] = True
    pair_distance, pair_collided, collided, crashed, tilt = task.events()
    np.testing.assert_array_equal(collided, (task.per_drone(pair_collided) > 0) & task.alive)
    events = dict(collided=collided, crashed=crashed, pair_distance=pair_distance, tilt=tilt)
    task.alive[1, 1] = False  # a removed drone: its terms are zero, and it counts in no pair
    names, block, rewards = task.rewards(previous, events)
    terms = dict(zip(names, block))

    rows, cols, alive = task.pair_rows, task.pair_cols, task.alive
    gap = pair_distance
    if horizon > 0:
        offset = task.positions[:, cols] - task.positions[:, rows]
        closing = task.velocities[:, cols] - task.velocities[:, rows]
        speed = (closing**2).sum(axis=-1)
        when = np.clip(-(offset * closing).sum(axis=-1) / np.where(speed > 0, speed, 1.0), 0.0, horizon)[..., None]
        gap = np.sqrt(((offset + closing * when) ** 2).sum(axis=-1))
    depth = np.clip(1.0 - (gap - 2.0 * task.safety_radius) / task.proximity_margin, 0.0, 1.0) * task.pair_alive()
    expected = {
        "progress": 10.0 * (previous - task.distance),
        "target": (task.distance < task.target_radius).astype(float),
        "proximity": -task.proximity_penalty * (depth @ task._incidence),
        "collision": -task.collision_penalty * collided,
        "crash": -10.0 * crashed,
        "attitude": -0.1 * task.tilt() ** 2,
    }
    assert np.any(expected["proximity"] < 0)  # the case is not trivial
    for name, value in expected.items():
        np.testing.assert_allclose(terms[name], np.where(alive, value, 0.0), rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(rewards, sum(np.where(alive, v, 0.0) for v in expected.values()), rtol=1e-6, atol=1e-6)
