"""``python -m sb3_multicritic``: train MultiCriticPPO on a 4-drone navigation fleet with the shipped
``zoo_configs/mcppo.yml`` entry (its warm start by behavior cloning the scripted fleet, then PPO for a short
budget), save the zip, plot the learning curve, replay one episode to a GIF and a trajectory plot, print a
summary; ``provenance.json`` beside the zip records what it trained with (resolved arguments, precision, versions,
CPU, commit). Run again after an interruption, it resumes from its checkpoint; run again after it trained, it keeps
the model (``--force`` retrains) and writes what is missing."""

import argparse
import json
import shutil
from pathlib import Path

import gymnasium as gym
from rich.console import Console
from rich.table import Table
from stable_baselines3.common.callbacks import CallbackList

import quad_envs  # noqa: F401  (registers the env ids)
from sb3_multicritic import MultiCriticPPO, similarity
from sb3_multicritic.common.callbacks import (
    BehaviorCloningCallback,
    InfoRatesCallback,
)
from sb3_multicritic.common.checkpoints import (
    attempt_logger,
    discard_checkpoint,
    remove_temporary_files,
    save_atomically,
    train_with_checkpoints,
    write_json_atomically,
)
from sb3_multicritic.common.type_aliases import CRITIC_MODES
from sb3_multicritic.plots import plot_learning_curves_from_logs
from sb3_multicritic.replay import replay
from sb3_multicritic.tools.cli import add_debug_flag, run_command
from sb3_multicritic.tools.provenance import provenance
from sb3_multicritic.tools.run_folders import progress_rows, vec_normalize_beside
from sb3_multicritic.tools.runtime import configure_cpu_training
from sb3_multicritic.zoo.entry import TrainingSetup, training_setup, zoo_env_kwargs, zoo_hyperparams

ENV_ID = "quad_envs/MultiQuadNav-v0"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--critic", choices=CRITIC_MODES, default="multi")
    parser.add_argument("--n-drones", type=int, default=4)
    parser.add_argument("--timesteps", type=int, default=60_000)
    parser.add_argument("--n-envs", type=int, default=None, help="default: the config's n_envs")
    parser.add_argument(
        "--expert-steps", type=int, default=None, help="expert steps of the warm start (default: the config's)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("runs/mcppo_nav4"))
    parser.add_argument("--force", action="store_true", help="retrain even if --output holds a complete model")
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    for flag, value in (
        ("--timesteps", args.timesteps),
        ("--n-envs", args.n_envs),
        ("--n-drones", args.n_drones),
        ("--expert-steps", args.expert_steps),
    ):
        if value is not None and value < 1:
            parser.error(f"{flag} must be a positive integer, got {value}")
    configure_cpu_training()
    console = Console()

    hyperparams, setup = training_setup(zoo_hyperparams(ENV_ID))
    callbacks = [InfoRatesCallback(), *setup.callbacks]  # the entry's warm start by behavior cloning
    for callback in callbacks:
        if isinstance(callback, BehaviorCloningCallback):
            if args.expert_steps is not None:
                callback.expert_steps = args.expert_steps
            callback.verbose = max(callback.verbose, 1)
    n_envs = args.n_envs or setup.n_envs
    env_kwargs = {**zoo_env_kwargs(ENV_ID), "n_drones": args.n_drones}
    settings = dict(
        critic=args.critic,
        n_drones=args.n_drones,
        timesteps=args.timesteps,
        n_envs=n_envs,
        expert_steps=args.expert_steps,
        seed=args.seed,
    )
    output = args.output
    if output.is_dir():
        remove_temporary_files(output)  # what a killed earlier run left half-written
    kept = _complete_model(output, settings, force=args.force, error=parser.error)
    if kept is not None:
        console.print(f"{output / 'model.zip'} is complete for these settings: kept (--force retrains)")
        discard_checkpoint(output)  # left by a run killed after its model.json, before it discarded its checkpoint
        model = kept
    else:
        model = _train(output, settings, hyperparams, callbacks, env_kwargs, setup, console, restart=args.force)
    curve = plot_learning_curves_from_logs(
        {args.critic: [progress_rows(output)]},
        "rollout/aggregated_reward",
        output / "learning_curve.png",
        title=f"{ENV_ID}, {args.n_drones} drones",
    )
    replay_env = setup.wrap(gym.make(ENV_ID, **env_kwargs))
    episode = replay(
        model,
        replay_env,
        gif=output / "replay.gif",
        png=output / "trajectories.png",
        seed=args.seed + 1000,
        vec_normalize=vec_normalize_beside(output / "model.zip"),
    )
    at_target, collided = episode["info"]["at_target"], bool(episode["info"]["collided"].any())

    table = Table(title=f"Replay of {output / 'model.zip'} ({episode['steps']} steps)")
    for column in ("drone", "return", "at target"):
        table.add_column(column, justify="right")
    for i, (value, reached) in enumerate(zip(episode["returns"], at_target)):
        table.add_row(str(i), f"{value:.1f}", "yes" if reached else "no")
    console.print(table)
    console.print(
        f"aggregated reward {episode['returns'].sum():.1f}, similarity {similarity(episode['returns']):.3f}, "
        f"collision: {'yes' if collided else 'no'}"
    )
    written = [output / "model.zip", output / "replay.gif", output / "trajectories.png", *([curve] if curve else [])]
    console.print(f"wrote {', '.join(str(path) for path in written)}")


def _complete_model(output: Path, settings: dict, force: bool, error) -> MultiCriticPPO | None:
    """The model of an earlier run of this command with the same ``settings`` (``model.json``), if complete."""
    record = output / "model.json"
    if force or not (output / "model.zip").exists() or not record.exists():
        return None
    recorded = json.loads(record.read_text())
    if recorded != settings:
        changed = ", ".join(
            f"{key} {recorded.get(key)!r} -> {value!r}" for key, value in settings.items() if recorded.get(key) != value
        )
        error(
            f"{output} holds a model trained with other settings ({changed}): pass --force to retrain it there, "
            "or another --output"
        )
    return MultiCriticPPO.load(output / "model.zip")


def _train(
    output: Path,
    settings: dict,
    hyperparams: dict,
    callbacks: list,
    env_kwargs: dict,
    setup: TrainingSetup,
    console: Console,
    restart: bool,
) -> MultiCriticPPO:
    """Train (or resume from the checkpoint) to ``settings["timesteps"]``; save ``model.zip``, then ``model.json``."""
    env = setup.make_vec_env(ENV_ID, settings["seed"], env_kwargs, n_envs=settings["n_envs"])
    console.print(
        f"Training MultiCriticPPO(critic={settings['critic']!r}) on {ENV_ID} with {settings['n_drones']} drones, "
        f"{settings['timesteps']:,} steps, zoo_configs/mcppo.yml: {hyperparams}, env {env_kwargs}"
    )
    output.mkdir(parents=True, exist_ok=True)
    (output / "model.json").unlink(missing_ok=True)  # the model there is no longer this command's complete one
    if restart:
        discard_checkpoint(output)
    if (output / "checkpoint.zip").exists():
        console.print(f"Resuming from {output / 'checkpoint.zip'}")
    else:
        shutil.rmtree(output / "logs", ignore_errors=True)  # the logs of an earlier, complete run
    try:
        model = train_with_checkpoints(
            MultiCriticPPO,
            env,
            settings["timesteps"],
            output,
            save_freq=max(settings["timesteps"] // 5, 1),
            callback=CallbackList(callbacks),
            model_kwargs=dict(policy="MlpPolicy", critic=settings["critic"], seed=settings["seed"], **hyperparams),
            logger=attempt_logger(output),
            progress_bar=True,
        )
    finally:
        env.close()
    save_atomically(model, output / "model.zip")
    write_json_atomically(output / "provenance.json", provenance(model))  # what it trained with
    write_json_atomically(output / "model.json", settings)  # written last: the model is complete
    discard_checkpoint(output)
    return model


if __name__ == "__main__":
    run_command(main)
