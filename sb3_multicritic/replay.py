"""Replay a saved model headless: frames to a GIF (or MP4), drone paths to a trajectory PNG.

python -m sb3_multicritic.replay runs/mcppo_nav4/model.zip --env quad_envs/MultiQuadNav-v0 --gif replay.gif --png paths.png
"""

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from rich.progress import track
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_multicritic.common.cli import add_debug_flag, run_command
from sb3_multicritic.common.vec_env import make_env


def replay(
    model: BaseAlgorithm,
    env: gym.Env,
    gif: str | Path | None = None,
    png: str | Path | None = None,
    seed: int | None = None,
    deterministic: bool = True,
    frame_every: int = 2,
    progress: bool = False,
) -> dict[str, Any]:
    """
    Play one episode of ``model`` on ``env``.

    :param model: the trained model
    :param env: the env, made with ``render_mode="rgb_array"`` when a ``gif`` is asked for
    :param gif: write the frames here (``.gif``, or ``.mp4`` with imageio's ffmpeg plugin)
    :param png: write the drones' paths here (envs with ``positions``, i.e. ``quad_envs``)
    :param seed: reset seed
    :param deterministic: use the deterministic policy
    :param frame_every: keep one frame in ``frame_every``
    :param progress: show a rich progress bar
    :return: ``returns`` (per component), ``steps``, ``frames`` (count), ``info`` (the last one)
    """
    import imageio.v2 as imageio

    from sb3_multicritic.plots import plot_trajectories

    if gif is not None and env.render_mode != "rgb_array":
        raise ValueError(f"a GIF needs an env made with render_mode='rgb_array', got render_mode={env.render_mode!r}")
    unwrapped = env.unwrapped
    if png is not None and not hasattr(unwrapped, "positions"):
        raise ValueError(f"a trajectory plot needs an env with drone positions (quad_envs), got {type(unwrapped).__name__}")
    obs, info = env.reset(seed=seed)
    frames = [env.render()] if gif is not None else []
    positions = [unwrapped.positions.copy()] if png is not None else []
    collisions: list[tuple[int, int, int]] = []
    returns, steps, done = None, 0, False
    limit = getattr(unwrapped, "max_episode_steps", None) or 10_000
    for _ in track(range(limit), description="replay", disable=not progress):
        obs, reward, terminated, truncated, info = env.step(model.predict(obs, deterministic=deterministic)[0])
        vector = np.asarray(info.get("reward_vector", [reward]), dtype=np.float64)
        returns = vector if returns is None else returns + vector
        steps += 1
        if gif is not None and steps % frame_every == 0:
            frames.append(env.render())
        if png is not None:
            positions.append(np.where(info["alive"][:, None], unwrapped.positions, np.nan))
            collisions += [(len(positions) - 1, i, j) for i, j in info.get("collision_pairs", [])]
        done = terminated or truncated
        if done:
            break
    fps = env.metadata.get("render_fps", 30) / frame_every
    if gif is not None and str(gif).endswith(".gif"):
        imageio.mimsave(gif, frames, duration=1000.0 / fps, loop=0)
    elif gif is not None:  # .mp4 and other video formats, through imageio's ffmpeg plugin
        imageio.mimsave(gif, frames, fps=fps)
    if png is not None:
        plot_trajectories(
            np.stack(positions),
            png,
            targets=getattr(unwrapped, "targets", None),
            collisions=collisions,
            control_hz=getattr(unwrapped, "control_hz", 30.0),
            title=f"{type(model).__name__}, {steps} steps",
        )
    return dict(returns=returns, steps=steps, frames=len(frames), info=info)


def main(argv: list[str] | None = None) -> None:
    from rich.console import Console

    import quad_envs  # noqa: F401  (registers quad_envs/...)
    import sb3_multicritic  # noqa: F401  (registers the toy env)

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=Path, help="a zip saved by MultiCriticPPO or PPO")
    parser.add_argument("--env", required=True, help="env id")
    parser.add_argument("--env-kwargs", nargs="*", default=[], help="key:value pairs (YAML values), e.g. n_drones:8")
    parser.add_argument("--gif", "--video", dest="gif", type=Path, help="frames to a .gif, or a .mp4 (imageio-ffmpeg)")
    parser.add_argument("--png", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    args.env_kwargs = parse_key_values(args.env_kwargs)
    env = make_env(args.env, args.env_kwargs, render_mode="rgb_array" if args.gif else None)
    model = load_model(args.model)
    require_matching_spaces(model, env, args.model, args.env, args.env_kwargs)
    result = replay(model, env, gif=args.gif, png=args.png, seed=args.seed, progress=True)
    Console().print(
        f"{result['steps']} steps, returns {np.round(result['returns'], 2).tolist()}; wrote "
        + ", ".join(str(path) for path in (args.gif, args.png) if path)
    )


def require_matching_spaces(
    model: BaseAlgorithm, env: gym.Env, model_path: Path, env_id: str, env_kwargs: dict[str, Any]
) -> None:
    """
    Exit with a message naming both sides when the model was trained on other observation or action spaces
    (an env built with other arguments, e.g. another ``n_drones`` or ``observe_neighbors``).
    """
    if model.observation_space != env.observation_space or model.action_space != env.action_space:
        raise SystemExit(
            f"{model_path} was trained for observations {model.observation_space} and actions {model.action_space}, "
            f"but {env_id} with {env_kwargs} has {env.observation_space} and {env.action_space}: "
            "pass the env arguments it was trained with (--env-kwargs, e.g. n_drones:8 observe_neighbors:3)"
        )


def parse_key_values(items: list[str]) -> dict[str, Any]:
    """``["n_drones:8", "wind:gusts"]`` to ``{"n_drones": 8, "wind": "gusts"}`` (values read as YAML)."""
    import yaml

    pairs = {}
    for item in items:
        if ":" not in item:
            raise SystemExit(f"--env-kwargs expects key:value pairs, got {item!r}")
        key, value = item.split(":", 1)
        pairs[key] = yaml.safe_load(value)
    return pairs


def load_model(path: str | Path) -> BaseAlgorithm:
    """Load a MultiCriticPPO or PPO zip, with a clear error for a missing file or a zip that is no model."""
    import zipfile

    from stable_baselines3 import PPO

    from sb3_multicritic import MultiCriticPPO

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No model file at {path}")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a model zip saved by Stable-Baselines3 (not a zip file)")
    with zipfile.ZipFile(path) as archive:
        if "data" not in archive.namelist():
            raise ValueError(f"{path} is not a model zip saved by Stable-Baselines3 (no 'data' entry)")
        algo = MultiCriticPPO if b"MultiCritic" in archive.read("data") else PPO
    return algo.load(path)


if __name__ == "__main__":
    run_command(main)
