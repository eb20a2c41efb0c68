"""Evaluate a trained model on an env: per-agent returns, aggregated reward, similarity, and, for the
quadcopter fleets, the share of drones at their targets, of episodes with a collision, and how close two drones came.

    python -m sb3_multicritic.evaluation runs/mcppo_nav4/model.zip --env quad_envs/MultiQuadNav-v0 --episodes 50
"""

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_multicritic.common.cli import add_debug_flag, run_command
from sb3_multicritic.common.metrics import similarity
from sb3_multicritic.common.vec_env import make_env


def evaluate(model: BaseAlgorithm, env: gym.Env, episodes: int, seed: int = 0, deterministic: bool = True) -> dict[str, Any]:
    """
    Play ``episodes`` episodes (reset seeds ``seed``, ``seed + 1``, ...).

    :return: ``per_agent_return`` (mean over episodes), ``aggregated_reward``, ``similarity``, ``success_rate``
        (``info["is_success"]`` at the end), ``collision_rate`` (episodes with any ``info["collided"]``),
        ``at_target_rate`` (mean of ``info["at_target"]`` at the end), ``closest_approach`` (the smallest distance
        between two alive drones in an episode, from ``info["positions"]``, mean over episodes; NaN without them),
        ``episode_returns``, ``mean_length``
    """
    returns, successes, collisions, at_target, lengths, closest = [], [], [], [], [], []
    for episode in range(episodes):
        obs, info = env.reset(seed=seed + episode)
        total, collided, done, length, nearest = None, False, False, 0, np.inf
        while not done:
            obs, reward, terminated, truncated, info = env.step(model.predict(obs, deterministic=deterministic)[0])
            vector = np.asarray(info.get("reward_vector", [reward]), dtype=np.float64)
            total = vector if total is None else total + vector
            collided |= bool(np.any(info.get("collided", False)))
            nearest = min(nearest, _closest_pair(info))
            length += 1
            done = terminated or truncated
        returns.append(total)
        successes.append(bool(info.get("is_success", False)))
        collisions.append(collided)
        at_target.append(float(np.mean(info["at_target"])) if "at_target" in info else float("nan"))
        lengths.append(length)
        closest.append(nearest if np.isfinite(nearest) else np.nan)
    mean_returns = np.mean(returns, axis=0)
    return dict(
        per_agent_return=mean_returns.tolist(),
        aggregated_reward=float(mean_returns.sum()),
        similarity=similarity(mean_returns),
        success_rate=float(np.mean(successes)),
        collision_rate=float(np.mean(collisions)),
        at_target_rate=float(np.mean(at_target)),
        closest_approach=float(np.mean(closest)),
        mean_length=float(np.mean(lengths)),
        episode_returns=[r.tolist() for r in returns],
    )


def _closest_pair(info: dict[str, Any]) -> float:
    """The smallest distance between two alive drones of one step (inf without positions or with one drone)."""
    if "positions" not in info:
        return np.inf
    positions = np.asarray(info["positions"], dtype=np.float64)
    positions = positions[np.broadcast_to(np.asarray(info.get("alive", True), dtype=bool), (len(positions),))]
    if len(positions) < 2:
        return np.inf
    rows, cols = np.triu_indices(len(positions), k=1)
    return float(np.linalg.norm(positions[rows] - positions[cols], axis=1).min())


def main(argv: list[str] | None = None) -> None:
    from rich.console import Console
    from rich.table import Table

    import quad_envs  # noqa: F401  (registers quad_envs/...)
    from sb3_multicritic.replay import (
        load_model,
        parse_key_values,
        require_matching_spaces,
    )

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=Path)
    parser.add_argument("--env", required=True)
    parser.add_argument("--env-kwargs", nargs="*", default=[], help="key:value pairs, e.g. n_drones:8")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=500_000)
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    env_kwargs = parse_key_values(args.env_kwargs)
    env = make_env(args.env, env_kwargs).unwrapped
    model = load_model(args.model)
    require_matching_spaces(model, env, args.model, args.env, env_kwargs)
    result = evaluate(model, env, args.episodes, seed=args.seed)
    table = Table(title=f"{args.model} on {args.env}, {args.episodes} episodes, deterministic")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key in (
        "aggregated_reward",
        "similarity",
        "at_target_rate",
        "collision_rate",
        "success_rate",
        "closest_approach",
        "mean_length",
    ):
        table.add_row(key, f"{result[key]:.3f}")
    table.add_row("per_agent_return", " ".join(f"{value:.1f}" for value in result["per_agent_return"]))
    Console().print(table)


if __name__ == "__main__":
    run_command(main)
