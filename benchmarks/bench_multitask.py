"""Multi-critic vs single-critic on the paper's environment duplication: N copies of a classic control task.

Trains MultiCriticPPO with each critic mode on ``MultiTaskEnv(env_id, n_copies)`` for several seeds (rl-zoo's
Pendulum hyperparameters), evaluates the deterministic policy, and reports per mode the mean return of each
copy, the aggregated return and the similarity (mean and standard deviation over seeds). Writes
``benchmarks/results/bench_multitask.json``.

    python benchmarks/bench_multitask.py [--env-id Pendulum-v1] [--copies 4] [--seeds 3] [--timesteps 100000]
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table
from stable_baselines3.common.env_util import make_vec_env

from sb3_multicritic import MultiCriticPPO, MultiTaskEnv, similarity
from sb3_multicritic.common.evaluation import evaluate

# rl-zoo3's tuned PPO hyperparameters for Pendulum-v1.
HYPERPARAMETERS = dict(
    n_steps=1024,
    gae_lambda=0.95,
    gamma=0.9,
    n_epochs=10,
    ent_coef=0.0,
    learning_rate=1e-3,
    clip_range=0.2,
    use_sde=True,
    sde_sample_freq=4,
)


def evaluate_copies(model: MultiCriticPPO, env_id: str, copies: int, episodes: int, seed: int) -> np.ndarray:
    """Per-copy returns of the deterministic policy, (episodes, copies)."""
    return np.asarray(evaluate(model, MultiTaskEnv(env_id, n_copies=copies), episodes, seed=seed)["episode_returns"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-id", default="Pendulum-v1")
    parser.add_argument("--copies", type=int, default=4)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--critics", nargs="+", default=["single", "hybrid", "multi"])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--output", type=Path, default=Path(__file__).parent / "results" / "bench_multitask.json")
    args = parser.parse_args()
    th.set_num_threads(1)

    results: dict[str, list[dict]] = {critic: [] for critic in args.critics}
    for seed in range(args.seeds):
        for critic in args.critics:
            env = make_vec_env(lambda: MultiTaskEnv(args.env_id, n_copies=args.copies), n_envs=4, seed=seed)
            model = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=seed, **HYPERPARAMETERS)
            start = time.perf_counter()
            model.learn(args.timesteps)
            returns = evaluate_copies(model, args.env_id, args.copies, args.episodes, seed=10_000 + seed)
            mean = returns.mean(axis=0)
            results[critic].append(
                dict(
                    seed=seed,
                    per_copy=mean.tolist(),
                    aggregated=float(mean.sum()),
                    similarity=similarity(mean),
                    seconds=time.perf_counter() - start,
                )
            )

    table = Table(
        title=f"{args.copies} x {args.env_id}, {args.timesteps:,} steps, {args.seeds} seeds, "
        f"{args.episodes} evaluation episodes each (mean ± std over seeds)"
    )
    for column in ("critic", "mean return per copy", "aggregated", "similarity"):
        table.add_column(column, justify="right")
    summary = {}
    for critic, runs in results.items():
        per_copy = np.array([run["per_copy"] for run in runs])
        aggregated = np.array([run["aggregated"] for run in runs])
        similarities = np.array([run["similarity"] for run in runs])
        summary[critic] = dict(
            per_copy_mean=per_copy.mean(axis=0).tolist(),
            aggregated_mean=float(aggregated.mean()),
            aggregated_std=float(aggregated.std()),
            similarity_mean=float(similarities.mean()),
            similarity_std=float(similarities.std()),
        )
        table.add_row(
            critic,
            " ".join(f"{value:.0f}" for value in per_copy.mean(axis=0)),
            f"{aggregated.mean():.0f} ± {aggregated.std():.0f}",
            f"{similarities.mean():.3f} ± {similarities.std():.3f}",
        )
    Console().print(table)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(
        json.dumps(
            dict(
                settings=vars(args) | dict(output=str(args.output)),
                hyperparameters=HYPERPARAMETERS,
                summary=summary,
                runs=results,
            ),
            indent=2,
        )
    )
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
