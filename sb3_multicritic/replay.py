"""Replay a saved model headless: frames to a GIF (or MP4), drone paths to a trajectory PNG.

python -m sb3_multicritic.replay runs/mcppo_nav4/model.zip --env quad_envs/MultiQuadNav-v0 --gif replay.gif --png paths.png
"""

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from sb3_multicritic.common.evaluation import evaluate
from sb3_multicritic.common.vec_env import make_env
from sb3_multicritic.tools.cli import add_debug_flag, parse_key_values, run_command
from sb3_multicritic.tools.run_folders import env_of, load_model, require_matching_spaces, vec_normalize_beside


def replay(
    model: BaseAlgorithm,
    env: gym.Env,
    gif: str | Path | None = None,
    png: str | Path | None = None,
    seed: int | None = None,
    deterministic: bool = True,
    frame_every: int = 2,
    progress: bool = False,
    vec_normalize: VecNormalize | None = None,
) -> dict[str, Any]:
    """
    Play one episode of ``model`` on ``env`` (:func:`~sb3_multicritic.common.evaluation.evaluate`), recording it.

    :param model: the trained model
    :param env: the env; for envs without drone positions (not quad_envs) made with ``render_mode="rgb_array"``
        when a ``gif`` is asked for
    :param gif: write the frames here, at real time (``.gif``, or ``.mp4`` with imageio's ffmpeg plugin): for
        quad_envs drawn from the recorded states (:func:`~sb3_multicritic.plots.flight_frames`), else the env's
        own frames
    :param png: write the drones' paths here (envs with ``positions``, i.e. ``quad_envs``)
    :param seed: reset seed
    :param deterministic: use the deterministic policy
    :param frame_every: keep one frame in ``frame_every``
    :param progress: show a rich progress bar
    :param vec_normalize: the training's VecNormalize statistics, to normalize the observations with
    :return: ``returns`` (per component), ``steps``, ``frames`` (count), ``info`` (the last one)
    """
    import imageio.v2 as imageio
    from rich.progress import Progress

    from sb3_multicritic.plots import flight_frames, plot_trajectories

    unwrapped = env.unwrapped
    drawn = hasattr(unwrapped, "positions")  # quad_envs: the frames are drawn from the recorded states
    if gif is not None and not drawn and env.render_mode != "rgb_array":
        raise ValueError(f"a GIF needs an env made with render_mode='rgb_array', got render_mode={env.render_mode!r}")
    if png is not None and not drawn:
        raise ValueError(f"a trajectory plot needs an env with drone positions (quad_envs), got {type(unwrapped).__name__}")
    frames: list[np.ndarray] = []
    positions: list[np.ndarray] = []
    collisions: list[tuple[int, int, int]] = []

    def record(step: dict[str, Any]) -> None:
        if gif is not None and not drawn and step["step"] % frame_every == 0:
            frames.append(env.render())
        if drawn and step["step"] == 0:
            positions.append(unwrapped.positions.copy())
        elif drawn:
            positions.append(np.where(step["info"]["alive"][:, None], unwrapped.positions, np.nan))
            collisions.extend((len(positions) - 1, i, j) for i, j in step["info"].get("collision_pairs", []))
        if step["step"] > 0:
            bar.advance(task)

    bar = Progress(transient=True, disable=not progress)
    task = bar.add_task("replay", total=getattr(unwrapped, "max_episode_steps", None))
    with bar:
        result = evaluate(model, env, 1, seed=seed, deterministic=deterministic, vec_normalize=vec_normalize, callback=record)
    steps, info = int(result["mean_length"]), result["last_info"]
    title = f"{type(model).__name__}, {steps} steps"
    control_hz = getattr(unwrapped, "control_hz", env.metadata.get("render_fps", 30))
    if gif is not None and drawn:
        frames = flight_frames(
            np.stack(positions),
            targets=getattr(unwrapped, "targets", None),
            collisions=collisions,
            control_hz=control_hz,
            arena=(unwrapped.arena_half_width, unwrapped.arena_height) if hasattr(unwrapped, "arena_half_width") else None,
            safety_radius=getattr(unwrapped, "safety_radius", 0.1),
            frame_every=frame_every,
            title=title,
        )
    fps = control_hz / frame_every  # real time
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
            control_hz=control_hz,
            title=title,
        )
    return dict(returns=np.asarray(result["episode_returns"][0]), steps=steps, frames=len(frames), info=info)


def main(argv: list[str] | None = None) -> None:
    from rich.console import Console

    import quad_envs  # noqa: F401  (registers quad_envs/...)
    import sb3_multicritic  # noqa: F401  (registers the toy env)

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=Path, help="a zip saved by MultiCriticPPO or PPO")
    parser.add_argument("--env", help="env id (default: the one saved in the zip's grid run or rl_zoo3 log folder)")
    parser.add_argument(
        "--env-kwargs", nargs="*", default=[], help="key:value pairs (YAML values), e.g. n_drones:8, over the folder's"
    )
    parser.add_argument("--gif", "--video", dest="gif", type=Path, help="frames to a .gif, or a .mp4 (imageio-ffmpeg)")
    parser.add_argument("--png", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    env_id, env_kwargs = env_of(args.model, args.env, parse_key_values(args.env_kwargs))
    env = make_env(env_id, env_kwargs)
    if args.gif and not hasattr(env.unwrapped, "positions"):  # not a fleet: the env's own frames
        env.close()
        env = make_env(env_id, env_kwargs, render_mode="rgb_array")
    model = load_model(args.model)
    require_matching_spaces(model, env, args.model, env_id, env_kwargs)
    statistics = vec_normalize_beside(args.model)
    result = replay(model, env, gif=args.gif, png=args.png, seed=args.seed, progress=True, vec_normalize=statistics)
    Console().print(
        f"{result['steps']} steps, returns {np.round(result['returns'], 2).tolist()}; wrote "
        + ", ".join(str(path) for path in (args.gif, args.png) if path)
    )


if __name__ == "__main__":
    run_command(main)
