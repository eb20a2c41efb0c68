"""``python -m sb3_multicritic``: train MultiCriticPPO on a 4-drone navigation fleet (short budget), save the
zip, replay one episode to a GIF and a trajectory plot, print a summary."""

import argparse
from pathlib import Path

import gymnasium as gym
import torch as th
from rich.console import Console
from rich.table import Table
from stable_baselines3.common.env_util import make_vec_env

import quad_envs  # noqa: F401  (registers the env ids)
from sb3_multicritic import MultiCriticPPO, similarity
from sb3_multicritic.replay import replay

ENV_ID = "quad_envs/MultiQuadNav-v0"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--critic", choices=["single", "hybrid", "multi"], default="multi")
    parser.add_argument("--n-drones", type=int, default=4)
    parser.add_argument("--timesteps", type=int, default=60_000)
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("runs/mcppo_nav4"))
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    console = Console()

    env_kwargs = dict(n_drones=args.n_drones)
    env = make_vec_env(ENV_ID, n_envs=args.n_envs, seed=args.seed, env_kwargs=env_kwargs)
    model = MultiCriticPPO("MlpPolicy", env, critic=args.critic, n_steps=512, batch_size=256, gamma=0.98, seed=args.seed)
    console.print(f"Training MultiCriticPPO(critic={args.critic!r}) on {ENV_ID} with {args.n_drones} drones, "
                  f"{args.timesteps:,} steps")
    model.learn(args.timesteps, progress_bar=True)
    args.output.mkdir(parents=True, exist_ok=True)
    model.save(args.output / "model.zip")
    replay_env = gym.make(ENV_ID, render_mode="rgb_array", render_size=(320, 240), **env_kwargs)
    episode = replay(model, replay_env, gif=args.output / "replay.gif", png=args.output / "trajectories.png", seed=args.seed + 1000)
    at_target, collided = episode["info"]["at_target"], bool(episode["info"]["collided"].any())

    table = Table(title=f"Replay of {args.output / 'model.zip'} ({episode['steps']} steps)")
    for column in ("drone", "return", "at target"):
        table.add_column(column, justify="right")
    for i, (value, reached) in enumerate(zip(episode["returns"], at_target)):
        table.add_row(str(i), f"{value:.1f}", "yes" if reached else "no")
    console.print(table)
    console.print(f"aggregated reward {episode['returns'].sum():.1f}, similarity {similarity(episode['returns']):.3f}, "
                  f"collision: {'yes' if collided else 'no'}")
    console.print(f"wrote {args.output / 'model.zip'}, {args.output / 'replay.gif'}, {args.output / 'trajectories.png'}")


if __name__ == "__main__":
    main()
