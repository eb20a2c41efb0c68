"""Each critic mode learns the toy env within a small budget, far beyond the noise of a random policy; the
navigation entry's warm start reaches its bar."""

import json

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO

ENV_KWARGS = dict(n_agents=2, reward_scales=[4.0, 1.0])


def _episode_returns(policy, n_episodes: int, seed: int) -> np.ndarray:
    """Per-agent returns of ``policy(obs) -> action`` over ``n_episodes``."""
    env = MultiAgentGoalEnv(**ENV_KWARGS)
    env.action_space.seed(seed)
    returns = []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = np.zeros(env.n_agents), False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs, env))
            total += info["reward_vector"]
            done = terminated or truncated
        returns.append(total)
    return np.array(returns)


@pytest.mark.parametrize("critic", ["single", "hybrid", "multi"])
def test_each_mode_learns_the_toy_env(critic):
    env = make_vec_env(MultiAgentGoalEnv, n_envs=4, seed=0, env_kwargs=ENV_KWARGS)
    model = MultiCriticPPO("MlpPolicy", env, critic=critic, n_steps=128, batch_size=128, seed=0)
    model.learn(24_000)

    n = 40
    random_returns = _episode_returns(lambda obs, env: env.action_space.sample(), n, seed=1000).sum(axis=1)
    trained_returns = _episode_returns(lambda obs, env: model.predict(obs, deterministic=True)[0], n, seed=1000).sum(axis=1)
    noise = random_returns.std() / np.sqrt(n) + trained_returns.std() / np.sqrt(n)
    improvement = trained_returns.mean() - random_returns.mean()
    assert improvement > 8 * noise, f"{critic}: improvement {improvement:.1f} vs noise {noise:.2f}"
    # Both agents learn, not only the dominant one (the random policy stays near its start).
    per_agent_random = _episode_returns(lambda obs, env: env.action_space.sample(), n, seed=1000).mean(axis=0)
    per_agent_trained = _episode_returns(lambda obs, env: model.predict(obs, deterministic=True)[0], n, seed=1000).mean(axis=0)
    assert np.all(per_agent_trained > 0.5 * per_agent_random), (per_agent_trained, per_agent_random)


@pytest.mark.slow
def test_multi_critic_learns_eight_imbalanced_agents():
    """A longer run (slow): 8 agents, agent 0's reward 10x; every agent ends far closer to its goal than at random."""
    kwargs = dict(n_agents=8, reward_scales=[10.0] + [1.0] * 7)
    env = make_vec_env(MultiAgentGoalEnv, n_envs=8, seed=0, env_kwargs=kwargs)
    model = MultiCriticPPO("MlpPolicy", env, critic="multi", n_steps=256, batch_size=256, seed=0)
    model.learn(150_000)
    evaluation = MultiAgentGoalEnv(**kwargs)
    returns = []
    for episode in range(20):
        obs, _ = evaluation.reset(seed=2000 + episode)
        total, done = np.zeros(8), False
        while not done:
            obs, _, terminated, truncated, info = evaluation.step(model.predict(obs, deterministic=True)[0])
            total += info["reward_vector"]
            done = terminated or truncated
        returns.append(total / np.array(kwargs["reward_scales"]))  # per-agent distances, unscaled
    per_agent = np.mean(returns, axis=0)
    assert np.all(per_agent > -20.0), per_agent  # a random policy scores about -34 per agent


@pytest.mark.slow
def test_the_navigation_entry_warm_start_avoids_collisions():
    """The shipped 4-drone navigation entry's warm start alone (slow): the clone of the scripted fleet gets 90% of the
    drones to their targets with at most 5% of episodes in a collision, the bar its PPO fine-tuning keeps."""
    import gymnasium as gym

    import quad_envs  # noqa: F401  (registers the env ids)
    from sb3_multicritic.common.evaluation import evaluate
    from sb3_multicritic.zoo.entry import pop_callbacks, zoo_env_kwargs, zoo_hyperparams

    env_id = "quad_envs/MultiQuadNav-v0"
    hyperparams, env_kwargs = zoo_hyperparams(env_id), {**zoo_env_kwargs(env_id), "n_drones": 4}
    callbacks = pop_callbacks(hyperparams)
    env = make_vec_env(env_id, n_envs=hyperparams.pop("n_envs"), seed=0, env_kwargs=env_kwargs)
    model = MultiCriticPPO("MlpPolicy", env, critic="multi", seed=0, **hyperparams)
    model.learn(0, callback=callbacks)
    metrics = evaluate(model, gym.make(env_id, **env_kwargs).unwrapped, 20, seed=500_000)
    assert metrics["at_target_rate"] >= 0.9 and metrics["collision_rate"] <= 0.05, metrics


@pytest.mark.slow
def test_the_from_scratch_entry_learns_two_drones(tmp_path):
    """No expert, no cloning: the from-scratch entry at 2 drones, 2M steps (about 4 minutes on one core here with 5
    epochs; 11.6 minutes with the entry's 10 beside a training run and the test suite),
    evaluated deterministically on the Bullet env, gets at least 80% of its drones to their targets."""
    from sb3_multicritic.experiments.grid import PROFILES, grid, run_one

    profile = {**PROFILES["local"], "n_drones": [2], "critics": ["multi"], "seeds": 1, "timesteps": 2_000_000}
    (spec,) = grid(**{**profile, "eval_episodes": 50})
    assert "callback" not in spec.hyperparams and spec.timesteps == 2_000_000
    assert run_one(spec, tmp_path)["status"] == "done"
    metrics = json.loads((tmp_path / spec.name / "metrics.json").read_text())
    assert metrics["num_timesteps"] >= 2_000_000
    assert metrics["at_target_rate"] >= 0.8, metrics
    assert metrics["eval_env_kwargs"]["collision_mode"] == "end"  # judged as the task ends episodes, not as trained
