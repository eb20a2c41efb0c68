"""FleetMetricsCallback: collision and at-target rates from the episodes' infos."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from quad_envs import MultiQuadNavEnv
from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common.callbacks import FleetMetricsCallback


class ScriptedFleet(gym.Wrapper):
    """The toy env (32-step episodes) with a collision at step 5 of every other episode, and agent 0 at target."""

    episodes = -1

    def reset(self, **kwargs):
        self.episodes += 1
        self.t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        info["collided"] = np.array([self.t == 5 and self.episodes % 2 == 0, False])
        info["at_target"] = np.array([True, False])
        return obs, reward, terminated, truncated, info


def test_rates_match_the_scripted_episodes(tmp_path):
    env = make_vec_env(lambda: ScriptedFleet(MultiAgentGoalEnv(n_agents=2)), n_envs=1, seed=0)
    model = MultiCriticPPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = FleetMetricsCallback()
    model.learn(256, callback=callback)  # 8 episodes: 4 with a collision
    assert list(callback.collisions) == [True, False] * 4
    rows = (tmp_path / "progress.csv").read_text().splitlines()
    last = dict(zip(rows[0].split(","), rows[-1].split(",")))
    assert float(last["rollout/collision_rate"]) == pytest.approx(0.5)
    assert float(last["rollout/at_target_rate"]) == pytest.approx(0.5)


def test_logged_on_the_quadcopter_env(tmp_path):
    env = make_vec_env(MultiQuadNavEnv, n_envs=2, seed=0, env_kwargs=dict(n_drones=3, episode_seconds=1.0))
    model = MultiCriticPPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(256, callback=FleetMetricsCallback())
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"rollout/collision_rate", "rollout/at_target_rate", "rollout/success_rate", "rollout/similarity"} <= set(header)
