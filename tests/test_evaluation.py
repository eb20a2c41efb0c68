"""sb3_multicritic.evaluation: the metrics of a trained model, and its command."""

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from quad_envs import MultiQuadNavEnv
from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO, similarity
from sb3_multicritic.evaluation import evaluate, main


def test_metrics_are_those_of_the_episodes():
    model = MultiCriticPPO("MlpPolicy", make_vec_env(MultiAgentGoalEnv, n_envs=1), n_steps=32, batch_size=32)
    env = MultiAgentGoalEnv(n_agents=2)
    result = evaluate(model, env, episodes=3, seed=7)
    returns = np.array(result["episode_returns"])
    assert returns.shape == (3, 2) and result["mean_length"] == 32
    np.testing.assert_allclose(result["per_agent_return"], returns.mean(axis=0))
    assert result["aggregated_reward"] == pytest.approx(returns.mean(axis=0).sum())
    assert result["similarity"] == pytest.approx(similarity(returns.mean(axis=0)))
    assert result["collision_rate"] == 0.0 and result["success_rate"] == 0.0
    again = evaluate(model, MultiAgentGoalEnv(n_agents=2), episodes=3, seed=7)
    assert again["episode_returns"] == result["episode_returns"]  # seeded, deterministic


def test_command_on_a_fleet(tmp_path, capsys):
    env = make_vec_env(MultiQuadNavEnv, n_envs=1, env_kwargs=dict(n_drones=2, episode_seconds=1.0))
    MultiCriticPPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1).learn(32).save(tmp_path / "m.zip")
    main(
        [
            str(tmp_path / "m.zip"),
            "--env",
            "quad_envs/MultiQuadNav-v0",
            "--env-kwargs",
            "n_drones:2",
            "episode_seconds:1.0",
            "--episodes",
            "2",
        ]
    )
    output = capsys.readouterr().out
    assert "at_target_rate" in output and "collision_rate" in output
    with pytest.raises(SystemExit, match=r"m.zip was trained for observations .*\(30,\).*\(42,\).*pass the env arguments"):
        main(
            [
                str(tmp_path / "m.zip"),
                "--env",
                "quad_envs/MultiQuadNav-v0",
                "--env-kwargs",
                "n_drones:2",
                "observe_neighbors:1",
            ]
        )


class _Still:
    """A "model" whose action is all zeros (a drone fleet holds its starts)."""

    def __init__(self, size):
        self.size = size

    def predict(self, obs, deterministic=True):
        return np.zeros(self.size, dtype=np.float32), None


def test_closest_approach_is_the_smallest_gap_between_two_drones():
    env = MultiQuadNavEnv(n_drones=2, episode_seconds=0.5, arena_half_width=3.0)
    starts = [[0.0, 0.0, 1.0], [0.0, 0.7, 1.0]]
    result = evaluate(_Still(6), _FixedStarts(env, starts), episodes=2)
    assert result["closest_approach"] == pytest.approx(0.7, abs=0.02)  # hovering drones drift by millimetres
    assert np.isnan(evaluate(_Still(4), MultiAgentGoalEnv(n_agents=2), episodes=1)["closest_approach"])


class _FixedStarts:
    """The env, reset to given starts."""

    def __init__(self, env, starts):
        self.env, self.starts = env, starts

    def reset(self, seed=None):
        return self.env.reset(seed=seed, options=dict(starts=self.starts))

    def step(self, action):
        return self.env.step(action)
