"""Evaluate a trained model on an env: per-agent returns, aggregated reward, similarity, and, for the
quadcopter fleets, the share of drones at their targets, of episodes with a collision, and how close two drones came.

    python -m sb3_multicritic.evaluation runs/mcppo_nav4/model.zip --env quad_envs/MultiQuadNav-v0 --episodes 50
    python -m sb3_multicritic.evaluation logs/mcppo/quad_envs-MultiQuadNav-v0_1/quad_envs-MultiQuadNav-v0.zip \
        --json evaluation.json

The env id and arguments default to those saved in the zip's folder (a grid run or an rl_zoo3 log; ``--env-kwargs``
override them, e.g. ``collision_mode:end``), and VecNormalize statistics saved with the zip normalize the
observations. The loop is :func:`sb3_multicritic.common.evaluation.evaluate`; with ``--batched`` it is
:func:`~sb3_multicritic.common.evaluation.evaluate_vector` on the env's batched version (quad_envs' fleets), one
env per episode: the same episodes as without it, to within the simulators' agreement, in a fraction of the time.
``--json`` also writes the metrics (per-episode returns included) with the env, its arguments, the seed and the
model they came from, atomically.
"""

import argparse
from pathlib import Path

import gymnasium as gym

from sb3_multicritic.common.checkpoints import write_json_atomically
from sb3_multicritic.common.evaluation import evaluate, evaluate_vector
from sb3_multicritic.common.vec_env import make_batched_env, make_env
from sb3_multicritic.tools.cli import add_debug_flag, parse_key_values, run_command
from sb3_multicritic.tools.run_folders import env_of, load_model, require_matching_spaces, vec_normalize_beside

__all__ = ["evaluate", "main"]


def main(argv: list[str] | None = None) -> None:
    from rich.console import Console
    from rich.table import Table

    import quad_envs  # noqa: F401  (registers quad_envs/...)

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=Path)
    parser.add_argument("--env", help="env id (default: the one saved in the zip's grid run or rl_zoo3 log folder)")
    parser.add_argument(
        "--env-kwargs", nargs="*", default=[], help="key:value pairs, e.g. n_drones:8 (over those saved in the folder)"
    )
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=500_000)
    parser.add_argument(
        "--batched",
        action="store_true",
        help="play the episodes at once on the env's batched version (quad_envs' fleets: the same episodes, faster)",
    )
    parser.add_argument("--json", type=Path, help="also write the metrics to this JSON file")
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    env_id, env_kwargs = env_of(args.model, args.env, parse_key_values(args.env_kwargs))
    if args.batched and gym.spec(env_id).vector_entry_point is None:
        raise ValueError(f"--batched needs an env with a batched version (a vector_entry_point), {env_id} has none")
    env = make_batched_env(env_id, args.episodes, env_kwargs) if args.batched else make_env(env_id, env_kwargs).unwrapped
    model = load_model(args.model)
    require_matching_spaces(model, env, args.model, env_id, env_kwargs)
    statistics = vec_normalize_beside(args.model)
    if args.batched:
        result = evaluate_vector(model, env, seed=args.seed, vec_normalize=statistics)
    else:
        result = evaluate(model, env, args.episodes, seed=args.seed, vec_normalize=statistics)
    normalized = ", observations normalized with the saved VecNormalize statistics" if statistics is not None else ""
    batched = " (batched)" if args.batched else ""
    table = Table(title=f"{args.model} on {env_id}{batched} {env_kwargs}, {args.episodes} episodes, deterministic{normalized}")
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
    if args.json is not None:
        record = dict(model=str(args.model), env_id=env_id, env_kwargs=env_kwargs, episodes=args.episodes)
        record.update(seed=args.seed, deterministic=True, batched=args.batched)
        write_json_atomically(args.json, {**record, **{k: v for k, v in result.items() if k != "last_info"}})


if __name__ == "__main__":
    run_command(main)
