"""``python -m sb3_multicritic``: train MultiCriticPPO on the toy k-agent env, save the zip, print a summary."""

import argparse
from pathlib import Path

import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table
from stable_baselines3.common.env_util import make_vec_env

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO, similarity


def _evaluate(model: MultiCriticPPO | None, env_kwargs: dict, n_episodes: int = 20) -> np.ndarray:
    """Per-agent returns of the deterministic policy (random actions when ``model`` is None)."""
    env = MultiAgentGoalEnv(**env_kwargs)
    env.action_space.seed(0)
    returns = np.zeros((n_episodes, env.n_agents))
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        done = False
        while not done:
            action = env.action_space.sample() if model is None else model.predict(obs, deterministic=True)[0]
            obs, _, terminated, truncated, info = env.step(action)
            returns[episode] += info["reward_vector"]
            done = terminated or truncated
    return returns


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--critic", choices=["single", "hybrid", "multi"], default="multi")
    parser.add_argument("--n-agents", type=int, default=4)
    parser.add_argument("--timesteps", type=int, default=50_000)
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("runs/toy_mcppo"))
    args = parser.parse_args(argv)
    th.set_num_threads(1)

    env_kwargs = dict(n_agents=args.n_agents)
    env = make_vec_env(MultiAgentGoalEnv, n_envs=args.n_envs, seed=args.seed, env_kwargs=env_kwargs)
    model = MultiCriticPPO("MlpPolicy", env, critic=args.critic, n_steps=256, batch_size=256, seed=args.seed, verbose=0)
    model.learn(args.timesteps, progress_bar=True)
    args.output.mkdir(parents=True, exist_ok=True)
    model.save(args.output / "model")

    table = Table(title=f"MultiCriticPPO critic={args.critic}, {args.n_agents} agents, {args.timesteps} steps")
    table.add_column("policy")
    table.add_column("mean return per agent")
    table.add_column("aggregated")
    table.add_column("similarity")
    for name, returns in [("random", _evaluate(None, env_kwargs)), ("trained", _evaluate(model, env_kwargs))]:
        mean = returns.mean(axis=0)
        table.add_row(name, " ".join(f"{value:.1f}" for value in mean), f"{mean.sum():.1f}", f"{similarity(mean):.3f}")
    console = Console()
    console.print(table)
    console.print(f"model saved to {args.output / 'model.zip'}")


if __name__ == "__main__":
    main()
