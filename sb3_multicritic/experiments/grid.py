"""The paper's experiment grid: env x number of drones x critic mode x seed, one folder per run.

A run folder holds ``config.json``, ``logs/attempt_<k>/progress.csv`` (one per start, so a resumed run keeps its
earlier log), ``checkpoint.zip`` while it trains, and at the end ``model.zip`` and ``metrics.json`` (written last:
a run whose ``metrics.json`` has the grid's budget is complete and is skipped; one of a smaller budget goes on from
its ``model.zip`` to the grid's; it also records the wall time of the run's last attempt and what the run trained
with: every resolved argument of the algorithm, the precision of its hidden layers, the versions, the CPU and the
commit, :func:`~sb3_multicritic.tools.provenance.provenance`). A failed
run leaves ``error.txt`` and the grid goes on.

A process trains a run only while it holds the run's lock (``run.lock``, released by the system when the process
dies), so no two processes train one run, and a rerun takes over the runs of a killed grid at once. The local
backend trains each run in a fresh worker process that exits when the runner does (even when the runner is
killed), and a worker that dies marks its run failed and the grid goes on. Ctrl-C or SIGTERM to the runner stops
the grid with a checkpoint of every run in progress (the workers save theirs at their next env step; a second
Ctrl-C kills them at once), so that the same command resumes each run from where it stopped.
"""

import json
import os
import platform
import signal
import sys
import threading
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sb3_multicritic.common.checkpoints import write_json_atomically
from sb3_multicritic.tools.cli import sigterm_as_ctrl_c
from sb3_multicritic.zoo.entry import training_setup, zoo_env_kwargs, zoo_hyperparams

#: Every profile trains the from-scratch entry (``zoo_configs/mcppo_from_scratch.yml``, on the batched env) with the
#: same hyperparameters for every critic mode. ``quick`` fits the 2-core development machine in under an hour;
#: ``local`` is the paper's fleets at the entry's own budget, 6M steps per run (where its 4-drone curves flatten),
#: about 22 hours of that machine with two workers, run over several sessions; ``paper`` is the paper's own budget
#: (8 seeds of 150K episodes, at most 240 steps each: 36M steps per run), for a cluster; ``dynamic`` trains
#: ``zoo_configs/mcppo_dynamic.yml`` (drones join, leave and come back) with all four critics. ``fair`` and
#: ``fair-joint-actor`` train each critic on its own tuned entry (``zoo_configs/fair_<critic>.yml``, from
#: ``tune-pick``); ``shared-critic`` sets the parameter-shared critic beside multi and single at n = 7 and 14 on the
#: from-scratch entry; a profile's ``overrides`` replace keys of the entries, as ``--hyperparams`` does.
#: The paper's three critics; ``--critics shared`` adds the parameter-shared one.
PAPER_CRITICS = ["single", "hybrid", "multi"]
_FROM_SCRATCH = dict(env_id="quad_envs/MultiQuadNav-v0", critics=PAPER_CRITICS, config="mcppo_from_scratch")
_PAPER_FLEETS = [2, 3, 4, 5, 6, 7, 10, 14]
_FAIR = dict(
    env_id="quad_envs/MultiQuadNav-v0",
    critics=[*PAPER_CRITICS, "shared"],
    config={critic: f"fair_{critic}" for critic in (*PAPER_CRITICS, "shared")},
)
#: The fair grid's networks: the tuned entries' (the from-scratch entry's) with the hidden layers' rational tanh
#: (``fast_tanh``: within 5 ulp of torch.tanh, no hyperparameter changed; 1.1-1.4x the training steps/s) and, with
#: the shared actor, its per-slot networks a block of rows at a time (``slot_chunk_rows``: the same values to float32
#: rounding; 1.1x more at 14 drones).
_FAIR_NETWORKS = "dict(shared_actor={shared}, net_arch=dict(pi=[128, 128], vf=[128, 128]), fast_tanh=True{chunks})"
PROFILES: dict[str, dict[str, Any]] = {
    "quick": dict(_FROM_SCRATCH, n_drones=[2, 4, 6], seeds=5, timesteps=500_000, eval_episodes=20),
    "local": dict(_FROM_SCRATCH, n_drones=_PAPER_FLEETS, seeds=5, timesteps=6_000_000, eval_episodes=100),
    "paper": dict(_FROM_SCRATCH, n_drones=_PAPER_FLEETS, seeds=8, timesteps=150_000 * 240, eval_episodes=100),
    # the fair comparison: every arm on its own tuned entry (zoo_configs/fair_<critic>.yml, written by tune-pick)
    "fair": dict(
        _FAIR,
        n_drones=[4, 7, 14],
        seeds=8,
        timesteps=6_000_000,
        eval_episodes=100,
        overrides=dict(policy_kwargs=_FAIR_NETWORKS.format(shared=True, chunks=", slot_chunk_rows=1024")),
    ),
    # the paper's own actor, one MLP from the joint state to the joint action, on the tuned entries; it learns far
    # more slowly (docs/results/fair/joint_actor_pilot), so n = 4 gets what the item's ~30 core-hours allow
    "fair-joint-actor": dict(
        _FAIR,
        critics=PAPER_CRITICS,
        n_drones=[4, 7],
        seeds=5,
        timesteps={4: 20_000_000, 7: 6_000_000},
        eval_episodes=100,
        overrides=dict(policy_kwargs=_FAIR_NETWORKS.format(shared=False, chunks="")),
    ),
    # the parameter-shared critic against multi and single on the from-scratch entry, before the tuned fair grid
    "shared-critic": dict(
        _FROM_SCRATCH,
        critics=["single", "multi", "shared"],
        n_drones=[7, 14],
        seeds=3,
        timesteps=6_000_000,
        eval_episodes=100,
    ),
    # fleets that change during the episode (zoo_configs/mcppo_dynamic.yml), every critic on that one recipe
    "dynamic": dict(
        _FROM_SCRATCH,
        critics=[*PAPER_CRITICS, "shared"],
        config="mcppo_dynamic",
        n_drones=[4, 7],
        seeds=5,
        timesteps=6_000_000,
        eval_episodes=100,
    ),
}


def budget_per_fleet(timesteps: int | dict[int, int], n_drones: list[int]) -> dict[int, int]:
    """The budget of each number of drones: ``timesteps`` for all, or its entry for each.

    :raises ValueError: when a budget per fleet misses an n of ``n_drones``
    """
    if not isinstance(timesteps, dict):
        return {n: int(timesteps) for n in n_drones}
    missing = [n for n in n_drones if n not in timesteps]
    if missing:
        raise ValueError(f"a budget per number of drones needs one for every n of the grid: none for n = {missing}")
    return {n: int(timesteps[n]) for n in n_drones}


def describe_budget(timesteps: int | dict[int, int]) -> str:
    """``6,000,000`` or ``12,000,000 at n = 4, 6,000,000 at n = 7``."""
    if not isinstance(timesteps, dict):
        return f"{int(timesteps):,}"
    return ", ".join(f"{int(steps):,} at n = {n}" for n, steps in sorted(timesteps.items()))


@dataclass(frozen=True)
class RunSpec:
    """One cell of the grid (one seed)."""

    env_id: str
    n_drones: int
    critic: str
    seed: int
    timesteps: int
    hyperparams: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    eval_episodes: int = 10
    #: ``gym.make`` arguments besides ``n_drones`` (the ``env_kwargs`` of the zoo_configs entry)
    env_kwargs: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    @property
    def name(self) -> str:
        """The run's folder, relative to the grid's root."""
        return f"{self.env_id.replace('/', '-')}/n{self.n_drones}/{self.critic}/seed{self.seed}"


def grid(
    env_id: str,
    n_drones: list[int],
    critics: list[str],
    seeds: int,
    timesteps: int | dict[int, int],
    hyperparams: dict[str, Any] | None = None,
    eval_episodes: int = 10,
    env_kwargs: dict[str, Any] | None = None,
    from_scratch: bool = False,
    config: str | Path | dict[str, str | Path] | None = None,
    overrides: dict[str, Any] | None = None,
    first_seed: int = 0,
) -> list[RunSpec]:
    """
    Every (n, critic, seed) run, seeds first so that an interrupted grid has comparable cells done.

    :param hyperparams: MultiCriticPPO arguments and the entry's setup keys (``n_envs``, ``callback``, ...; see
        :mod:`sb3_multicritic.zoo.entry`); default: the env's entry in ``zoo_configs/mcppo.yml``
    :param env_kwargs: env arguments besides ``n_drones``; default: that entry's ``env_kwargs``
    :param from_scratch: drop the ``callback`` key (the navigation entry's warm start by behavior cloning)
    :param config: the hyperparameter file of the defaults (e.g. ``zoo_configs/mcppo_from_scratch.yml``), or the
        name of a shipped one (``"mcppo_from_scratch"``); or one per critic, ``{critic: file}`` (each arm's tuned
        entry), which must name every critic of the grid
    :param overrides: keys that replace the entry's (rl_zoo3's ``--hyperparams``, e.g. ``{"ratio": "per_dim"}``;
        ``env_kwargs`` is merged into the entry's, its keys winning), checked as the file's are; not the grid's own axes
    :raises ValueError: for an override of ``critic`` or ``n_timesteps`` (the grid's ``critics``, ``timesteps``), or
        a ``config`` per critic that misses a critic of the grid
    :param first_seed: the seeds are ``first_seed, ..., first_seed + seeds - 1`` (fresh seeds for re-runs)
    :param timesteps: the budget per run, or per number of drones (``{n: steps}``, naming every n of the grid)
    """
    axes = sorted(set(overrides or {}) & {"critic", "n_timesteps", "policy"})
    if axes:
        raise ValueError(
            f"the grid sets {', '.join(axes)} itself (critic: its critics; n_timesteps: its timesteps; policy: "
            "MlpPolicy), so an override cannot: use --critics or --timesteps"
        )
    budgets = budget_per_fleet(timesteps, n_drones)
    configs = config if isinstance(config, dict) else {critic: config for critic in critics}
    missing = [critic for critic in critics if critic not in configs]
    if missing:
        raise ValueError(f"a hyperparameter file per critic needs one for every critic of the grid: none for {missing}")
    recipes = {}
    for critic in critics:
        recipe = zoo_hyperparams(env_id, configs[critic], overrides) if hyperparams is None else hyperparams
        if from_scratch:
            recipe = {key: value for key, value in recipe.items() if key != "callback"}
        kwargs = zoo_env_kwargs(env_id, configs[critic], overrides) if env_kwargs is None else env_kwargs
        recipes[critic] = (recipe, kwargs)
    return [
        RunSpec(env_id, n, critic, seed, budgets[n], recipes[critic][0], eval_episodes, recipes[critic][1])
        for seed in range(first_seed, first_seed + seeds)
        for n in n_drones
        for critic in critics
    ]


class RunLock:
    """
    The exclusive lock of a run folder, ``<folder>/run.lock`` (``fcntl.flock``): one process holds it at a time
    and the system releases it when that process dies, so a killed process leaves no stale lock behind.

    :param folder: the run folder
    """

    def __init__(self, folder: Path):
        self.path = Path(folder) / "run.lock"
        self._file: Any = None

    def acquire(self, timeout: float = 10.0) -> bool:
        """Take the lock, waiting up to ``timeout`` seconds for another holder (a killed grid's worker exiting)."""
        import fcntl

        handle = open(self.path, "a+")
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    handle.close()
                    return False
                time.sleep(0.2)
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()} {platform.node()}\n")
        handle.flush()
        self._file = handle
        return True

    def holder(self) -> str:
        """The ``pid host`` of the process that last took the lock."""
        return self.path.read_text().strip() if self.path.exists() else "unknown"

    def release(self) -> None:
        if self._file is not None:
            self._file.close()  # closing the file releases the flock
            self._file = None


def run_one(spec: RunSpec, root: str | Path, num_threads: int = 1) -> dict[str, Any]:
    """
    Train, evaluate and record one run; skip it if complete, resume it from its checkpoint if interrupted, leave
    it (status ``"busy"``) if another live process holds its lock.

    :param num_threads: torch threads of the training (recorded as ``machine.torch_threads``)

    :return: ``{"name", "status": "skipped" | "done" | "resumed" | "failed" | "busy", ...}``
    """
    folder = Path(root) / spec.name
    if _complete(folder, spec) and not (folder / "checkpoint.zip").exists():
        return dict(name=spec.name, status="skipped")
    folder.mkdir(parents=True, exist_ok=True)
    lock = RunLock(folder)
    if not lock.acquire():
        return dict(name=spec.name, status="busy", error=f"trained by another process (pid, host: {lock.holder()})")
    try:
        from sb3_multicritic.common.checkpoints import (
            discard_checkpoint,
            remove_temporary_files,
            vecnormalize_path,
        )

        remove_temporary_files(folder)  # of a killed process: nobody else writes here while we hold the lock
        if _complete(folder, spec):  # completed by the lock's previous holder
            discard_checkpoint(folder)  # left if it was killed between metrics.json and discarding it
            return dict(name=spec.name, status="skipped")
        if (folder / "metrics.json").exists():  # complete at a smaller budget: its final model goes on
            for source in (folder / "model.zip", vecnormalize_path(folder / "model.zip")):
                if source.exists():
                    os.replace(source, folder / source.name.replace("model", "checkpoint", 1))
            if not (folder / "checkpoint.zip").exists():
                budget = json.loads((folder / "metrics.json").read_text())["timesteps"]
                error = (
                    f"{spec.name} was trained with a budget of {budget:,} steps (metrics.json) and its model.zip is "
                    f"not here to go on to {spec.timesteps:,}: bring the model, or another --root"
                )
                return dict(name=spec.name, status="failed", error=error)
            (folder / "metrics.json").unlink()  # last: a kill before it leaves the checkpoint to go on from
        resumed = (folder / "checkpoint.zip").exists()
        try:
            metrics = _train_and_evaluate(spec, folder, num_threads)
        except Exception:  # a failed run is reported and the grid goes on
            (folder / "error.txt").write_text(traceback.format_exc())
            return dict(name=spec.name, status="failed", error=traceback.format_exc(limit=3))
        (folder / "error.txt").unlink(missing_ok=True)
        write_json_atomically(folder / "metrics.json", metrics)
        discard_checkpoint(folder)  # model.zip is the final model
        return dict(name=spec.name, status="resumed" if resumed else "done")
    finally:
        lock.release()


def _complete(folder: Path, spec: RunSpec) -> bool:
    """
    Whether the run in ``folder`` is complete at ``spec``'s budget (``metrics.json``).

    :raises ValueError: when it was trained past the budget (a grid of fewer steps over its results), or with
        other hyperparameters or env arguments (its ``config.json``: a changed entry over old results)
    """
    _require_same_recipe(folder, spec)
    if not (folder / "metrics.json").exists():
        return False
    budget = json.loads((folder / "metrics.json").read_text()).get("timesteps", spec.timesteps)
    if budget > spec.timesteps:
        raise ValueError(
            f"{folder}: trained with a budget of {budget:,} steps, more than this grid's {spec.timesteps:,}: use the "
            "budget it was run with (--timesteps) or another --root"
        )
    return budget == spec.timesteps


#: Settings that leave the learning unchanged (the info dicts the batched env builds for SB3).
_NOT_RECIPE = {"info_keys"}


def _require_same_recipe(folder: Path, spec: RunSpec) -> None:
    """:raises ValueError: naming the first setting where the run in ``folder`` (its ``config.json``) differs from ``spec``"""
    if not (folder / "config.json").exists():
        return
    saved = json.loads((folder / "config.json").read_text())
    wanted = json.loads(json.dumps(asdict(spec), default=str))
    for group in ("hyperparams", "env_kwargs"):
        old, new = saved.get(group, {}), wanted[group]
        for key in sorted((set(old) | set(new)) - _NOT_RECIPE):
            if old.get(key) != new.get(key):
                raise ValueError(
                    f"{folder}: trained with {group} {key}={old.get(key)!r}, this grid asks for {new.get(key)!r} "
                    "(config.json): a changed hyperparameter file over earlier results; use another --root"
                )


def _exit_with(parent_pid: int, period: float = 0.2) -> None:
    """End this process as soon as its parent is gone (this process re-parented), whatever killed the parent."""
    while os.getppid() == parent_pid:
        time.sleep(period)
    os._exit(1)


def _worker(spec: RunSpec, root: str, results: Any, parent_pid: int, num_threads: int) -> None:
    """
    A grid worker process: one run, its result sent back; it dies with the runner and leaves Ctrl-C to it. SIGTERM
    (from the runner when it is stopped) ends its training with a checkpoint: status ``"interrupted"``.
    """
    from sb3_multicritic.common.checkpoints import TrainingInterrupted

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with, args=(parent_pid,), daemon=True).start()
    try:
        result = run_one(spec, root, num_threads)
    except TrainingInterrupted as interrupted:
        result = dict(name=spec.name, status="interrupted", error=str(interrupted))
    results.send(result)
    results.close()


def _worker_died(spec: RunSpec, root: Path, exitcode: int | None) -> dict[str, Any]:
    """The result of a run whose worker process died without a result; ``error.txt`` says how."""
    how = f"was killed by signal {-exitcode}" if exitcode is not None and exitcode < 0 else f"exited with code {exitcode}"
    error = (
        f"the worker process training {spec.name} {how} before finishing the run; run the grid again to resume it "
        "from its last checkpoint"
    )
    (root / spec.name).mkdir(parents=True, exist_ok=True)
    (root / spec.name / "error.txt").write_text(error + "\n")
    return dict(name=spec.name, status="failed", error=error)


def _receive(receiver: Any) -> dict[str, Any] | None:
    """A worker's result if it sent one (None: the pipe is empty or closed by a dead worker)."""
    try:
        return receiver.recv() if receiver.poll() else None
    except (EOFError, OSError):
        return None


def _run_in_worker_processes(specs: list[RunSpec], root: Path, workers: int, num_threads: int) -> list[dict[str, Any]]:
    """
    Each run in a fresh spawned process, ``workers`` at a time; a dead worker's run is failed and the rest go on.
    The first Ctrl-C or SIGTERM stops the workers with their checkpoints (:func:`_stop_workers`), then raises
    KeyboardInterrupt; a second one, or any other exception, kills them.
    """
    import multiprocessing
    from multiprocessing.connection import wait

    context = multiprocessing.get_context("spawn")
    results: list[dict[str, Any] | None] = [None] * len(specs)
    queue = list(range(len(specs)))
    running: dict[Any, tuple[int, Any, Any]] = {}  # process sentinel -> (spec index, process, result receiver)
    with sigterm_as_ctrl_c():
        try:
            while queue or running:
                while queue and len(running) < workers:
                    index = queue.pop(0)
                    receiver, sender = context.Pipe(duplex=False)
                    process = context.Process(
                        target=_worker,
                        args=(specs[index], str(root), sender, os.getpid(), num_threads),
                        daemon=True,
                        name=f"grid worker: {specs[index].name}",
                    )
                    process.start()
                    sender.close()
                    running[process.sentinel] = (index, process, receiver)
                receivers = {receiver: sentinel for sentinel, (_, _, receiver) in running.items()}
                for ready in wait([*running, *receivers]):
                    if ready in receivers:  # a result: taken before the worker exits, so that it never blocks on the pipe
                        if receivers[ready] in running:  # (else its worker's exit came first in this batch: read there)
                            index, _, receiver = running[receivers[ready]]
                            results[index] = results[index] or _receive(receiver)
                    elif ready in running:
                        index, process, receiver = running.pop(ready)
                        process.join()
                        results[index] = results[index] or _receive(receiver)
                        receiver.close()
                        if results[index] is None:
                            results[index] = _worker_died(specs[index], root, process.exitcode)
        except KeyboardInterrupt:
            _stop_workers(running)
            raise
        finally:  # an exception or a second Ctrl-C in the runner: the workers go with it (their checkpoints stay)
            for _, process, receiver in running.values():
                process.kill()
                process.join()
                receiver.close()
    return results  # type: ignore[return-value]


#: How long a stopped runner waits for its workers' checkpoints before it kills them: a worker reaches its next env
#: step after the update in progress (SIGTERM kills at once a worker that is starting or evaluating its final model).
STOP_TIMEOUT = 600.0


def _stop_workers(running: dict[Any, tuple[int, Any, Any]]) -> None:
    """SIGTERM to every running worker, then wait (at most :data:`STOP_TIMEOUT`) until each has saved and exited."""
    from multiprocessing.connection import wait

    if running:
        print(
            f"stopping: {len(running)} run(s) in progress save a checkpoint at their next env step (Ctrl-C again kills them)",
            file=sys.stderr,
            flush=True,
        )
    for _, process, _ in running.values():
        process.terminate()
    deadline = time.monotonic() + STOP_TIMEOUT
    while running and time.monotonic() < deadline:
        for ready in wait(list(running), timeout=deadline - time.monotonic()):
            _, process, receiver = running.pop(ready)
            process.join()
            receiver.close()


def _train_and_evaluate(spec: RunSpec, folder: Path, num_threads: int = 1) -> dict[str, Any]:
    from stable_baselines3.common.callbacks import CallbackList

    import quad_envs  # noqa: F401  (registers the env ids in worker processes)
    from sb3_multicritic import MultiCriticPPO
    from sb3_multicritic.common.callbacks import InfoRatesCallback
    from sb3_multicritic.common.checkpoints import (
        attempt_logger,
        save_atomically,
        train_with_checkpoints,
    )
    from sb3_multicritic.common.evaluation import evaluate, evaluation_env_kwargs
    from sb3_multicritic.common.vec_env import make_env
    from sb3_multicritic.tools.provenance import provenance
    from sb3_multicritic.tools.runtime import configure_cpu_training

    configure_cpu_training(num_threads)
    started = time.perf_counter()
    write_json_atomically(folder / "config.json", asdict(spec))
    hyperparams, setup = training_setup(spec.hyperparams)
    env_kwargs = {**spec.env_kwargs, "n_drones": spec.n_drones}
    env = setup.make_vec_env(spec.env_id, spec.seed, env_kwargs)
    logger = attempt_logger(folder)
    model_kwargs = dict(policy="MlpPolicy", critic=spec.critic, seed=spec.seed, **hyperparams)
    save_freq = max(spec.timesteps // 10, 1)
    model = train_with_checkpoints(
        MultiCriticPPO,
        env,
        spec.timesteps,
        folder,
        save_freq,
        model_kwargs=model_kwargs,
        callback=CallbackList([InfoRatesCallback(), *setup.callbacks]),
        logger=logger,
    )
    save_atomically(model, folder / "model.zip")
    env.close()

    eval_env_kwargs = evaluation_env_kwargs(spec.env_id, env_kwargs)
    eval_env = setup.wrap(make_env(spec.env_id, eval_env_kwargs).unwrapped)
    metrics = evaluate(
        model, eval_env, spec.eval_episodes, seed=1_000_000 + 1000 * spec.seed, vec_normalize=model.get_vec_normalize_env()
    )
    metrics.pop("last_info")
    eval_env.close()
    rollout = model.n_steps * model.n_envs
    return dict(
        **asdict(spec),
        num_timesteps=int(model.num_timesteps),
        iterations=int(model.num_timesteps // rollout),
        wall_seconds=time.perf_counter() - started,
        **provenance(model),  # algorithm, arguments, ratio, normalize_value, precision, machine
        eval_env_kwargs=eval_env_kwargs,
        **metrics,
    )


def run_grid(
    specs: list[RunSpec],
    root: str | Path,
    backend: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    num_threads: int = 1,
) -> list[dict[str, Any]]:
    """
    Run every spec: local worker processes (a fresh one per run; with one worker, in this process) or Ray tasks.

    :param backend: ``"local"`` or ``"ray"``
    :param workers: parallel runs (default: the number of cores)
    :param ray_address: an existing Ray cluster (default: start a local instance)
    :param num_threads: torch threads per run (one is fastest for several runs side by side; two let a lone long
        run use both cores of a small machine); a Ray task reserves as many CPUs
    :return: one status per spec, in order
    :raises TypeError, ValueError: before any run, when an env of the grid cannot be built with its kwargs
    """
    from sb3_multicritic.common.vec_env import check_env_kwargs

    if num_threads < 1:
        raise ValueError(f"num_threads must be a positive number of torch threads per run, got {num_threads}")
    for spec in {(spec.env_id, repr(spec.env_kwargs), spec.n_drones): spec for spec in specs}.values():
        check_env_kwargs(spec.env_id, {**spec.env_kwargs, "n_drones": spec.n_drones})
    root = Path(root)
    for spec in specs:  # a run trained past this grid's budget stops the grid here
        _complete(root / spec.name, spec)
    root.mkdir(parents=True, exist_ok=True)
    workers = workers or os.cpu_count() or 1
    if backend == "local":
        if workers == 1:
            return [run_one(spec, root, num_threads) for spec in specs]
        return _run_in_worker_processes(specs, root, workers, num_threads)
    if backend == "ray":
        from sb3_multicritic.common.joint_envs import require

        ray = require("ray", "distributed")
        started = not ray.is_initialized()
        if started:
            ray.init(
                address=ray_address, num_cpus=None if ray_address else workers, include_dashboard=False, log_to_driver=False
            )
        try:
            task = ray.remote(num_cpus=num_threads)(run_one)
            return ray.get([task.remote(spec, str(root), num_threads) for spec in specs])
        finally:
            if started:
                ray.shutdown()
    raise ValueError(f"Unknown backend {backend!r}: expected 'local' or 'ray'")
