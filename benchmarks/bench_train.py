"""Training throughput: SB3 PPO vs MultiCriticPPO (single, hybrid, multi, shared) side by side, for k agents, each
configuration's update-only ceiling and its peak memory.

Every run trains from scratch with the same settings (SB3's PPO defaults and 8 envs unless given), in this one
process with one torch thread; runs are interleaved (each repeat runs every configuration once) and the table
reports the median steps/s and its ratio to PPO's median for the same k. ``--env toy`` (default) is the
PyBullet-free k-agent env, nearly free to step, so the table shows the algorithms' own cost; ``--env quad`` is
``quad_envs/MultiQuadNav-v0`` with k drones (DummyVecEnv over the Bullet env), ``--env batched`` the same env
batched (``vectorization_mode="vector_entry_point"``). The ceiling of a run is what its update alone allows:
after ``learn``, ``train()`` is timed again on the stored rollout (the same networks, minibatches and epochs; no
env, no collection), and ceiling steps/s = n_steps x n_envs / that time; "of ceiling" is end-to-end / ceiling. The
update's GFLOP/s are its matrix products (torch's ``FlopCounterMode`` on one minibatch) over its time, next to the
core's sgemm rate measured in the same run.
``--arch`` sets ``net_arch`` (pi and vf) and ``--shared-actor`` the parameter-shared actor of
:class:`~sb3_multicritic.common.policies.MultiCriticPolicy` (SB3's PPO has neither, so it is left out then).
``--mixed-precision`` adds each critic mode again with the policy's ``mixed_precision`` (hidden layers in
bfloat16), ``--fast-tanh`` with its ``fast_tanh`` (the hidden layers' rational ``tanh``), each side by side with the
plain run, and their ratio. ``--slot-chunk-rows N`` adds each mode with per-slot networks (``--shared-actor``, or
the shared critic) again with ``slot_chunk_rows=N`` (the per-slot networks a block of N rows at a time), compared
with the same mode without it (with ``--fast-tanh``: both with ``fast_tanh``).
The peak memory is the process's resident high-water mark over one run (reset before it: Linux ``clear_refs``),
env and model included. ``--algos`` runs a subset. Writes ``benchmarks/results/bench_train_<env>.json`` (or
``--output``).

    python benchmarks/bench_train.py [--env toy|quad|batched] [--agents 2 4 8 14] [--repeats 5] [--timesteps 16384]
        [--n-envs 8] [--n-steps 2048] [--batch-size 64] [--n-epochs 10] [--arch 64 64] [--shared-actor] [--logging]
        [--mixed-precision] [--fast-tanh] [--slot-chunk-rows 1024] [--algos single multi shared]
        [--info-keys is_success]
"""

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import quad_envs  # noqa: F401  (registers the ids)
from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common.callbacks import InfoRatesCallback
from sb3_multicritic.common.vec_env import make_vec_env_from_id
from sb3_multicritic.tools.runtime import configure_cpu_training

ALGOS = {
    "PPO (SB3)": (PPO, {}),
    "single": (MultiCriticPPO, dict(critic="single")),
    "hybrid": (MultiCriticPPO, dict(critic="hybrid")),
    "multi": (MultiCriticPPO, dict(critic="multi")),
    "shared": (MultiCriticPPO, dict(critic="shared")),
}
#: Each critic mode again with one policy setting, as "<critic><suffix>": the flag, the suffix, the setting.
VARIANTS = {
    "mixed_precision": (" bf16", dict(mixed_precision=True)),
    "fast_tanh": (" fast tanh", dict(fast_tanh=True)),
}
#: With --logging: "multi" again with a CSV logger and InfoRatesCallback, to measure what logging costs.
LOGGED = "multi + CSV log + InfoRatesCallback"


def make_env(name: str, n_agents: int, n_envs: int, seed: int, info_keys: list[str] | None = None):
    """
    The toy env with ``n_agents`` agents, or the quadcopter navigation env with as many drones (``info_keys``: the
    batched env's per-env info keys, None for all).
    """
    if name == "toy":
        return make_vec_env(MultiAgentGoalEnv, n_envs=n_envs, seed=seed, env_kwargs=dict(n_agents=n_agents))
    mode = "vector_entry_point" if name == "batched" else "sync"
    kwargs = dict(n_drones=n_agents)
    return make_vec_env_from_id("quad_envs/MultiQuadNav-v0", n_envs, seed, kwargs, mode, info_keys=info_keys)


def update_flops(model) -> float:
    """
    FLOPs of one ``train()``: one minibatch's forward and backward counted by torch's ``FlopCounterMode`` (its
    matrix products), times the minibatches of a ``train()``.
    """
    from torch.utils.flop_counter import FlopCounterMode

    data = next(model.rollout_buffer.get(model.batch_size))
    with FlopCounterMode(display=False) as counter:
        if isinstance(model, MultiCriticPPO):
            loss = model._losses(data, 0.2, None, False)[0]
        else:
            values, log_prob, entropy = model.policy.evaluate_actions(data.observations, data.actions)
            loss = values.sum() + log_prob.sum() + entropy.sum()
        loss.backward()
    model.policy.optimizer.zero_grad()
    minibatches = -(-model.n_steps * model.n_envs // model.batch_size) * model.n_epochs
    return counter.get_total_flops() * minibatches


def reset_peak_memory() -> None:
    """Reset the process's peak resident memory (Linux: ``/proc/self/clear_refs``), so that the next run's peak is its
    own; a no-op elsewhere."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def peak_memory_mib() -> float:
    """The process's peak resident memory since :func:`reset_peak_memory` (``VmHWM``), MiB; NaN where unknown."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def sgemm_gflops(rows: int = 2048, width: int = 256, repeats: int = 30) -> float:
    """The core's float32 matrix-product rate now: a (rows, width) x (width, width) product, median of ``repeats``."""
    a, b = th.randn(rows, width), th.randn(width, width)
    for _ in range(3):
        a @ b
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - start)
    return 2 * rows * width * width / float(np.median(times)) / 1e9


def steps_per_second(
    env_name: str,
    algo_class,
    algo_kwargs: dict,
    settings: dict,
    n_agents: int,
    timesteps: int,
    seed: int,
    logging: bool = False,
) -> tuple[float, float]:
    """
    Steps/s of one ``learn(timesteps)`` from a fresh model (model construction excluded), its update-only ceiling,
    the update's GFLOP/s and the process's peak resident memory during the run (MiB; env and model included).
    """
    settings = dict(settings)
    reset_peak_memory()
    env = make_env(env_name, n_agents, settings.pop("n_envs"), seed, settings.pop("info_keys", None))
    model = algo_class("MlpPolicy", env, seed=seed, **settings, **algo_kwargs)
    callback = None
    if logging:
        folder = tempfile.mkdtemp()
        model.set_logger(configure(folder, ["csv"]))
        callback = InfoRatesCallback()
    start = time.perf_counter()
    model.learn(timesteps, callback=callback)
    elapsed = time.perf_counter() - start
    start = time.perf_counter()
    model.train()  # the last rollout again: the update alone
    update = time.perf_counter() - start
    gflops = update_flops(model) / update / 1e9
    peak = peak_memory_mib()
    env.close()
    return model.num_timesteps / elapsed, model.n_steps * model.n_envs / update, gflops, peak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", choices=["toy", "quad", "batched"], default="toy")
    parser.add_argument("--agents", type=int, nargs="+", default=[2, 4, 8, 14])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--timesteps", type=int, default=16384)
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--n-steps", type=int, default=2048)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--n-epochs", type=int, default=10)
    parser.add_argument(
        "--arch", type=int, nargs="+", default=None, help="hidden layers of actor and critics (default: SB3's [64, 64])"
    )
    parser.add_argument(
        "--shared-actor", action="store_true", help="MultiCriticPolicy's parameter-shared actor (drops SB3's PPO)"
    )
    parser.add_argument("--logging", action="store_true", help=f"also run {LOGGED!r}")
    parser.add_argument(
        "--algos", nargs="+", choices=list(ALGOS), default=None, help="the configurations to run (default: all)"
    )
    parser.add_argument("--mixed-precision", action="store_true", help="also run each critic mode with mixed_precision=True")
    parser.add_argument("--fast-tanh", action="store_true", help="also run each critic mode with fast_tanh=True")
    parser.add_argument("--slot-chunk-rows", type=int, default=None, help="also run the per-slot modes with slot_chunk_rows=N")
    parser.add_argument(
        "--info-keys", nargs="*", default=None, help="with --env batched: the info keys of the per-env dicts (default: all)"
    )
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    output = args.output or Path(__file__).parent / "results" / f"bench_train_{args.env}.json"
    configure_cpu_training()
    settings = dict(n_envs=args.n_envs, n_steps=args.n_steps, batch_size=args.batch_size, n_epochs=args.n_epochs)
    if args.info_keys is not None:
        settings["info_keys"] = args.info_keys
    policy_kwargs = {}
    if args.arch:
        policy_kwargs["net_arch"] = dict(pi=args.arch, vf=args.arch)
    if args.shared_actor:
        policy_kwargs["shared_actor"] = True

    chosen = args.algos or list(ALGOS)
    algos = {
        name: (cls, dict(kwargs))
        for name, (cls, kwargs) in ALGOS.items()
        if name in chosen and not (args.shared_actor and cls is PPO)
    }
    for _, kwargs in algos.values():
        if policy_kwargs:
            kwargs["policy_kwargs"] = policy_kwargs
    configs = {name: (algo_class, algo_kwargs, False) for name, (algo_class, algo_kwargs) in algos.items()}
    variants = {}  # variant name: the plain config it is compared with
    for flag, (suffix, setting) in VARIANTS.items():
        if getattr(args, flag):
            for critic in [name for name in ("single", "hybrid", "multi", "shared") if name in configs]:
                kwargs = dict(configs[critic][1])
                kwargs["policy_kwargs"] = dict(kwargs.get("policy_kwargs", {}), **setting)
                configs[critic + suffix] = (MultiCriticPPO, kwargs, False)
                variants[critic + suffix] = critic
    if args.slot_chunk_rows is not None:
        for critic in [name for name in ("single", "hybrid", "multi", "shared") if name in configs]:
            if not (args.shared_actor or critic == "shared"):
                continue
            base = critic + VARIANTS["fast_tanh"][0] if args.fast_tanh else critic
            kwargs = dict(configs[base][1])
            kwargs["policy_kwargs"] = dict(kwargs.get("policy_kwargs", {}), slot_chunk_rows=args.slot_chunk_rows)
            configs[base + " chunked"] = (MultiCriticPPO, kwargs, False)
            variants[base + " chunked"] = base
    if args.logging:
        configs[LOGGED] = (MultiCriticPPO, dict(configs["multi"][1]), True)
    reference = next(iter(configs))
    samples: dict[tuple[int, str], list[tuple[float, ...]]] = {(k, name): [] for k in args.agents for name in configs}
    sgemm = []
    for repeat in range(args.repeats):
        sgemm.append(sgemm_gflops())
        for k in args.agents:
            for name, (algo_class, algo_kwargs, logging) in configs.items():
                samples[(k, name)].append(
                    steps_per_second(
                        args.env, algo_class, algo_kwargs, settings, k, args.timesteps, seed=repeat, logging=logging
                    )
                )

    table = Table(
        title=f"Training steps/s, {args.env} env, {settings}, {policy_kwargs or 'SB3 default networks'}, "
        f"median of {args.repeats}"
    )
    table.add_column("k agents", justify="right")
    for name in configs:
        table.add_column(f"{name} steps/s", justify="right")
    for name in list(configs)[1:]:
        table.add_column(f"{name} / {reference}", justify="right")
    for name in configs:
        table.add_column(f"{name} ceiling (of it)", justify="right")
    for name in configs:
        table.add_column(f"{name} update GFLOP/s (of sgemm)", justify="right")
    for name in configs:
        table.add_column(f"{name} peak MiB", justify="right")
    for name, plain in variants.items():
        table.add_column(f"{name} / {plain}", justify="right")
    if args.logging:
        table.add_column("logged / multi", justify="right")
    rows = []
    for k in args.agents:
        medians = {name: float(np.median([sample[0] for sample in samples[(k, name)]])) for name in configs}
        ceilings = {name: float(np.median([sample[1] for sample in samples[(k, name)]])) for name in configs}
        gflops = {name: float(np.median([sample[2] for sample in samples[(k, name)]])) for name in configs}
        peaks = {name: float(np.median([sample[3] for sample in samples[(k, name)]])) for name in configs}
        ratios = {name: medians[name] / medians[reference] for name in list(configs)[1:]}
        row = dict(
            n_agents=k,
            median_steps_per_s=medians,
            ratio_to=reference,
            ratios=ratios,
            update_ceiling_steps_per_s=ceilings,
            update_gflops=gflops,
            peak_memory_mib=peaks,
            of_ceiling={name: medians[name] / ceilings[name] for name in configs},
            samples={name: samples[(k, name)] for name in configs},
        )
        cells = [
            *(f"{medians[name]:,.0f}" for name in configs),
            *(f"{ratios[name]:.2f}x" for name in ratios),
            *(f"{ceilings[name]:,.0f} ({medians[name] / ceilings[name]:.0%})" for name in configs),
            *(f"{gflops[name]:.1f} ({gflops[name] / np.median(sgemm):.0%})" for name in configs),
            *(f"{peaks[name]:,.0f}" for name in configs),
        ]
        row["variant_ratios"] = {name: medians[name] / medians[plain] for name, plain in variants.items()}
        cells.extend(f"{ratio:.2f}x" for ratio in row["variant_ratios"].values())
        if args.logging:
            row["logging_ratio"] = medians[LOGGED] / medians["multi"]
            cells.append(f"{row['logging_ratio']:.2f}x")
        rows.append(row)
        table.add_row(str(k), *cells)
    Console(width=360).print(table)
    print(f"sgemm (2048 x 256 x 256, float32, one thread): {np.median(sgemm):.1f} GFLOP/s, median of {args.repeats}")

    output.parent.mkdir(parents=True, exist_ok=True)
    result = dict(
        sgemm_gflops=float(np.median(sgemm)),
        settings=dict(
            settings,
            policy_kwargs=policy_kwargs,
            env=args.env,
            timesteps=args.timesteps,
            repeats=args.repeats,
            torch_threads=1,
        ),
        machine=dict(
            processor=platform.processor() or platform.machine(), python=platform.python_version(), torch=th.__version__
        ),
        rows=rows,
    )
    output.write_text(json.dumps(result, indent=2))
    print(f"wrote {output}")


if __name__ == "__main__":
    main()
