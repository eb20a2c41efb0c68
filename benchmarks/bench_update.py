"""Where the update's time goes, at a training configuration's shapes, against the core's sgemm rate.

For each critic mode, on one stored rollout of the batched navigation env (the from-scratch entry's shapes by
default: 64 envs x 128 steps, minibatches of 2048, 5 epochs, a parameter-shared actor and [128, 128] networks, 3
observed neighbours), in this one process with one torch thread:

- ``train()``: the whole update (``train()`` timed again on the stored rollout, per minibatch), and its GFLOP/s
  (its matrix products, torch's ``FlopCounterMode``, over its time);
- ``networks``: the same minibatches through the networks alone, eager: the distribution and values
  (``MultiCriticPPO._losses``, the loss the update uses), backward and the optimizer's step, no logging and no
  early-stopping bookkeeping; the floor of ``train()`` in eager PyTorch;
- ``compiled``: the same with the loss under ``torch.compile`` (its first call, the compilation, reported apart:
  the longest over the repeats, as later ones find torch's cache);
- the share of ``train()``'s time in the matrix products, in ``tanh`` and its backward, and in copies (the biases
  written into the products' outputs), from ``torch.profiler``.

Runs alternate; the table shows medians. Writes ``benchmarks/results/bench_update.json`` (or ``--output``).

    python benchmarks/bench_update.py [--critics single hybrid multi] [--drones 4] [--repeats 3]
        [--n-envs 64] [--n-steps 128] [--batch-size 2048] [--n-epochs 5] [--arch 128 128] [--neighbors 3]
        [--mixed-precision]
"""

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch as th
from bench_train import sgemm_gflops, update_flops
from rich.console import Console
from rich.table import Table
from torch.profiler import ProfilerActivity, profile

import quad_envs  # noqa: F401  (registers the ids)
from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.common.vec_env import make_vec_env_from_id
from sb3_multicritic.tools.runtime import configure_cpu_training

#: The profiler's op names in each share of the update's time.
OP_GROUPS = {
    "products": ("aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm"),
    "tanh": ("aten::tanh", "aten::tanh_backward"),
    "copies": ("aten::copy_",),
}


def build_model(args: argparse.Namespace, critic: str) -> MultiCriticPPO:
    """A model of the configuration with one rollout collected (and one update done) on the batched env."""
    env_kwargs = dict(n_drones=args.drones, observe_neighbors=args.neighbors, collision_mode="remove")
    env = make_vec_env_from_id(
        "quad_envs/MultiQuadNav-v0", args.n_envs, 0, env_kwargs, "vector_entry_point", info_keys=["is_success"]
    )
    model = MultiCriticPPO(
        "MlpPolicy",
        env,
        critic=critic,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        policy_kwargs=dict(shared_actor=True, net_arch=dict(pi=args.arch, vf=args.arch), mixed_precision=args.mixed_precision),
        seed=0,
    )
    model.learn(args.n_steps * args.n_envs)
    return model


def minibatch_seconds(model: MultiCriticPPO, loss_fn, minibatches: list, repeats: int) -> float:
    """Median seconds of one minibatch's ``loss_fn``, backward and optimizer step, over ``repeats`` passes."""
    optimizer = model.policy.optimizer
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for data in minibatches:
            optimizer.zero_grad()
            loss_fn(data).backward()
            optimizer.step()
        times.append((time.perf_counter() - start) / len(minibatches))
    return float(np.median(times))


def op_shares(model: MultiCriticPPO) -> dict[str, float]:
    """The share of one ``train()``'s self CPU time in each of :data:`OP_GROUPS`."""
    with profile(activities=[ProfilerActivity.CPU]) as profiler:
        model.train()
    events = profiler.key_averages()
    total = sum(event.self_cpu_time_total for event in events)
    return {
        group: sum(event.self_cpu_time_total for event in events if event.key in names) / total
        for group, names in OP_GROUPS.items()
    }


def measure(args: argparse.Namespace, critic: str) -> dict[str, float]:
    """One sample of every figure of the table for ``critic``."""
    model = build_model(args, critic)
    n_minibatches = -(-args.n_steps * args.n_envs // args.batch_size) * args.n_epochs
    times = []
    for _ in range(3):
        start = time.perf_counter()
        model.train()
        times.append((time.perf_counter() - start) / n_minibatches)
    train = float(np.median(times))
    flops = update_flops(model) / n_minibatches
    minibatches = list(model.rollout_buffer.get(model.batch_size))

    progress, use_masks = model._current_progress_remaining, not model.rollout_buffer.all_alive
    clip_range = model.clip_range(progress)
    clip_range_vf = None if model.clip_range_vf is None else model.clip_range_vf(progress)

    def loss(data):
        return model._losses(data, clip_range, clip_range_vf, use_masks)[0]  # as train() calls it

    networks = minibatch_seconds(model, loss, minibatches, 3)
    compiled_loss = th.compile(loss)
    start = time.perf_counter()
    compiled_loss(minibatches[0]).backward()
    compile_seconds = time.perf_counter() - start
    compiled = minibatch_seconds(model, compiled_loss, minibatches, 3)
    return dict(
        train_ms=train * 1e3,
        train_gflops=flops / train / 1e9,
        networks_ms=networks * 1e3,
        networks_gflops=flops / networks / 1e9,
        compiled_ms=compiled * 1e3,
        compile_seconds=compile_seconds,
        **{f"{group}_share": share for group, share in op_shares(model).items()},
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--critics", nargs="+", default=["single", "hybrid", "multi"])
    parser.add_argument("--drones", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--n-envs", type=int, default=64)
    parser.add_argument("--n-steps", type=int, default=128)
    parser.add_argument("--batch-size", type=int, default=2048)
    parser.add_argument("--n-epochs", type=int, default=5)
    parser.add_argument("--arch", type=int, nargs="+", default=[128, 128])
    parser.add_argument("--neighbors", type=int, default=3)
    parser.add_argument("--mixed-precision", action="store_true", help="the policy's mixed_precision (bfloat16 hidden layers)")
    parser.add_argument("--output", type=Path, default=Path(__file__).parent / "results" / "bench_update.json")
    args = parser.parse_args()
    configure_cpu_training()
    samples: dict[str, list[dict[str, float]]] = {critic: [] for critic in args.critics}
    sgemm = []
    for _ in range(args.repeats):
        sgemm.append(sgemm_gflops())
        for critic in args.critics:
            samples[critic].append(measure(args, critic))
    rate = float(np.median(sgemm))
    medians = {critic: {key: float(np.median([s[key] for s in runs])) for key in runs[0]} for critic, runs in samples.items()}
    for critic, runs in samples.items():  # compiled once per process: later calls find torch's cache
        medians[critic]["compile_seconds"] = max(sample["compile_seconds"] for sample in runs)

    table = Table(
        title=f"The update per minibatch, {args.drones} drones, {args.n_envs} envs x {args.n_steps} steps, minibatch "
        f"{args.batch_size}, {args.n_epochs} epochs, [{', '.join(map(str, args.arch))}], shared actor, median of "
        f"{args.repeats} (sgemm {rate:.0f} GFLOP/s)"
    )
    for column in ("critic", "train() ms (of sgemm)", "networks ms (of sgemm)", "compiled ms", "compile s (first)"):
        table.add_column(column, justify="right")
    for column in ("products", "tanh + backward", "copies"):
        table.add_column(f"{column} of train()", justify="right")
    for critic, m in medians.items():
        table.add_row(
            critic,
            f"{m['train_ms']:.1f} ({m['train_gflops'] / rate:.0%})",
            f"{m['networks_ms']:.1f} ({m['networks_gflops'] / rate:.0%})",
            f"{m['compiled_ms']:.1f}",
            f"{m['compile_seconds']:.1f}",
            *(f"{m[f'{group}_share']:.0%}" for group in OP_GROUPS),
        )
    Console(width=240).print(table)

    args.output.parent.mkdir(parents=True, exist_ok=True)
    result = dict(
        sgemm_gflops=rate,
        settings={key: value for key, value in vars(args).items() if key != "output"},
        torch=th.__version__,
        machine=dict(processor=platform.processor() or platform.machine(), python=platform.python_version()),
        medians=medians,
        samples=samples,
    )
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
