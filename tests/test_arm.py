"""ArmEnv: the multi-objective robot arm with conflicting sub-targets and per-objective action slices."""

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env

import quad_envs  # noqa: F401  (registers quad_envs/Arm-v0)
from quad_envs import ArmEnv
from quad_envs.arm import OBJECTIVES
from sb3_multicritic import MultiCriticPPO


def test_check_env_and_registration():
    check_env(gym.make("quad_envs/Arm-v0").unwrapped, skip_render_check=True)


def test_reward_components_are_the_distances_of_their_own_links():
    env = ArmEnv()
    env.reset(seed=0)
    _, reward, _, _, info = env.step(env.action_space.sample())
    expected = -np.linalg.norm(info["targets"] - info["link_positions"], axis=1)
    np.testing.assert_allclose(info["reward_vector"], expected, rtol=1e-6)
    assert reward == pytest.approx(float(expected.sum()), rel=1e-6)
    assert env.reward_space.shape == (3,) and env.action_groups == [3, 2, 2]


@pytest.mark.parametrize("objective", range(3))
def test_each_objective_moves_only_its_own_joints(objective):
    env = ArmEnv()
    env.reset(seed=0)
    start = np.array([state[0] for state in p.getJointStates(env.robot, env.joints, physicsClientId=env.client)])
    action = np.zeros(7, dtype=np.float32)
    own = list(OBJECTIVES[objective]["joints"])
    action[own] = 0.5
    for _ in range(10):
        env.step(action)
    angles = np.array([state[0] for state in p.getJointStates(env.robot, env.joints, physicsClientId=env.client)])
    moved = np.abs(angles - start) > 0.05
    assert moved[own].all() and not np.delete(moved, own).any()


def test_sub_targets_move_and_conflict():
    env = ArmEnv()
    env.reset(seed=0)
    assert np.linalg.norm(env.targets(0.0) - env.targets(1.0), axis=1).min() > 0.05
    phases = env.targets(0.0) - env.centers
    assert not np.allclose(phases[0], phases[1])  # out of phase: one pose cannot serve all objectives


def test_multi_critic_ppo_takes_the_action_groups_from_the_env():
    model = MultiCriticPPO("MlpPolicy", make_vec_env(ArmEnv, n_envs=2, seed=0), n_steps=64, batch_size=64, n_epochs=1)
    assert model.action_groups == [3, 2, 2] and model.n_critics == 3
    model.learn(128)
    assert model.rollout_buffer.log_probs.shape[-1] == 7


def test_bad_settings():
    with pytest.raises(ValueError, match="physics_hz=100 must be a multiple of control_hz=30"):
        ArmEnv(physics_hz=100)
    with pytest.raises(ValueError, match="action must be 7 finite numbers"):
        env = ArmEnv()
        env.reset(seed=0)
        env.step(np.full(7, np.nan))
