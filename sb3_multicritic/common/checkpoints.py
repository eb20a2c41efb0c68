"""Atomic checkpoints during training, and resuming an interrupted training from the last one."""

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv, VecNormalize


def save_atomically(model: BaseAlgorithm, path: str | Path) -> Path:
    """
    ``model.save(path)`` through a temporary file and ``os.replace``, with the VecNormalize statistics of its
    env (if any) next to it as ``<name>_vecnormalize.pkl``: a reader never sees a half-written file.

    :return: the path of the zip
    """
    path = Path(path).with_suffix(".zip")
    path.parent.mkdir(parents=True, exist_ok=True)
    mine = f"{os.getpid()}.tmp"  # this process's temporary files: two processes saving the same path write apart
    temporary, stats_tmp = path.with_name(f".{path.stem}.{mine}.zip"), path.with_name(f".{path.stem}_vecnormalize.{mine}.pkl")
    try:
        model.save(temporary)
        os.replace(temporary, path)
        vec_normalize = model.get_vec_normalize_env()
        if vec_normalize is not None:
            vec_normalize.save(str(stats_tmp))
            os.replace(stats_tmp, vecnormalize_path(path))
    finally:
        temporary.unlink(missing_ok=True)
        stats_tmp.unlink(missing_ok=True)
    return path


def write_json_atomically(path: str | Path, data: Any) -> Path:
    """Write ``data`` as JSON to ``path`` through a temporary file beside it (values JSON lacks by their ``str``), so
    that a process killed while writing leaves the previous file (or none) and a temporary file that
    :func:`remove_temporary_files` removes."""
    import json

    path = Path(path)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(json.dumps(data, indent=2, default=str))
    os.replace(temporary, path)
    return path


def remove_temporary_files(folder: str | Path) -> list[Path]:
    """
    Remove the temporary files that processes killed in the middle of :func:`save_atomically` left in ``folder``;
    call it only where no other process is saving there (e.g. holding the folder's run lock).

    :return: the files removed
    """
    leftovers = [path for path in Path(folder).glob(".*.tmp*") if path.is_file()]
    for path in leftovers:
        path.unlink(missing_ok=True)
    return leftovers


def vecnormalize_path(model_path: str | Path) -> Path:
    """Where :func:`save_atomically` keeps the VecNormalize statistics of ``model_path``."""
    model_path = Path(model_path)
    return model_path.with_name(f"{model_path.with_suffix('').name}_vecnormalize.pkl")


class TrainingInterrupted(KeyboardInterrupt):
    """A stop request (Ctrl-C, SIGTERM) ended a training after saving its checkpoint ``path`` (at ``num_timesteps``)."""

    def __init__(self, path: str | Path, num_timesteps: int):
        super().__init__(f"interrupted: checkpoint at {num_timesteps:,} steps saved to {path}")
        self.path, self.num_timesteps = Path(path), num_timesteps


class AtomicCheckpointCallback(BaseCallback):
    """
    Saves the model (and VecNormalize statistics) atomically to ``<folder>/<name>.zip`` every ``save_freq`` steps
    and at the end of training.

    Checkpoints are taken between a policy update and the next rollout, so a training resumed from one
    (:func:`train_with_checkpoints`) redoes no update and ends at the same step count as an uninterrupted one.
    Setting ``stop_requested`` (Ctrl-C or SIGTERM does, in :func:`train_with_checkpoints`) ends the training at the
    next env step with a checkpoint of the last update: the rollout in progress is dropped, the step count set back
    to its start (``interrupted`` then reads True).

    :param folder: where the checkpoint goes
    :param save_freq: steps (all envs together) between checkpoints
    :param name: file name of the checkpoint, without ``.zip``
    """

    def __init__(self, folder: str | Path, save_freq: int, name: str = "checkpoint", verbose: int = 0):
        super().__init__(verbose)
        if save_freq < 1:
            raise ValueError(f"save_freq must be a positive number of steps, got {save_freq!r}")
        self.path = Path(folder) / f"{name}.zip"
        self.save_freq = save_freq
        self.stop_requested = self.interrupted = False
        self._saved_at = self._rollout_start = 0

    def _on_training_start(self) -> None:
        self._saved_at = self._rollout_start = self.model.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps - self._saved_at >= self.save_freq:
            self._save()
        self._rollout_start = self.model.num_timesteps

    def _on_step(self) -> bool:
        if self.stop_requested:
            self.model.num_timesteps, self.interrupted = self._rollout_start, True
            return False
        return True

    def _on_training_end(self) -> None:
        self._save()

    def _save(self) -> None:
        save_atomically(self.model, self.path)
        self._saved_at = self.model.num_timesteps
        if self.verbose >= 1:
            print(f"checkpoint at {self.model.num_timesteps} steps: {self.path}")


def train_with_checkpoints(
    algo_class: type[BaseAlgorithm],
    env: VecEnv,
    total_timesteps: int,
    folder: str | Path,
    save_freq: int,
    model_kwargs: dict[str, Any] | None = None,
    callback: BaseCallback | None = None,
    logger: Logger | None = None,
    **learn_kwargs: Any,
) -> BaseAlgorithm:
    """
    Train to ``total_timesteps``, resuming from ``<folder>/checkpoint.zip`` when an earlier training left one.

    :param algo_class: the algorithm, e.g. :class:`~sb3_multicritic.MultiCriticPPO`
    :param env: the training env; a VecNormalize env gets the checkpoint's statistics back
    :param total_timesteps: the step count to reach, counting the steps of the resumed checkpoint
    :param folder: the checkpoint folder
    :param save_freq: steps between checkpoints
    :param model_kwargs: arguments of a fresh model (``policy`` included), used when there is no checkpoint
    :param callback: more callbacks
    :param logger: an SB3 logger for the model (e.g. ``configure(folder, ["csv"])``)
    :return: the trained model
    :raises TrainingInterrupted: after Ctrl-C or SIGTERM (:func:`stop_on_interrupt`), with the checkpoint that
        resumes it
    """
    checkpoint = AtomicCheckpointCallback(folder, save_freq)
    callbacks = CallbackList([checkpoint] + ([callback] if callback is not None else []))
    if not checkpoint.path.exists():
        model, remaining = algo_class(env=env, **(model_kwargs or {})), total_timesteps
    else:
        stats = vecnormalize_path(checkpoint.path)
        if isinstance(env, VecNormalize) and stats.exists():
            loaded = VecNormalize.load(str(stats), env.venv)
            env.obs_rms, env.ret_rms = loaded.obs_rms, loaded.ret_rms
        model = algo_class.load(checkpoint.path, env=env)
        remaining, learn_kwargs = max(0, total_timesteps - model.num_timesteps), {**learn_kwargs, "reset_num_timesteps": False}
    if logger is not None:
        model.set_logger(logger)
    with stop_on_interrupt(checkpoint):
        model.learn(remaining, callback=callbacks, **learn_kwargs)
    if checkpoint.interrupted:
        raise TrainingInterrupted(checkpoint.path, model.num_timesteps)
    return model


#: The signals that stop a training with a checkpoint (Ctrl-C; ``kill``'s default, as a scheduler or the grid's runner
#: sends it), each with Python's default handler: a signal with another handler is left alone.
STOP_SIGNALS = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}


@contextmanager
def stop_on_interrupt(checkpoint: AtomicCheckpointCallback) -> Iterator[None]:
    """
    While in the block, the first Ctrl-C (SIGINT) or SIGTERM sets ``checkpoint.stop_requested`` (the training stops at
    its next env step with a checkpoint); a second one raises KeyboardInterrupt at once. A signal whose handler is not
    Python's default is left alone (SIGINT ignored, as in a grid worker or a job started with ``&`` by a shell without
    job control; a handler of the caller's), and nothing changes outside the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    handled = [signum for signum, default in STOP_SIGNALS.items() if signal.getsignal(signum) is default]

    def request_stop(signum: int, frame: Any) -> None:
        if checkpoint.stop_requested:
            raise KeyboardInterrupt
        checkpoint.stop_requested = True
        name = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
        print(f"\n{name}: saving a checkpoint at the next env step ({name} again quits without it)", file=sys.stderr)

    for signum in handled:
        signal.signal(signum, request_stop)
    try:
        yield
    finally:
        for signum in handled:
            signal.signal(signum, STOP_SIGNALS[signum])


def attempt_logger(folder: str | Path, formats: tuple[str, ...] = ("csv",)) -> Logger:
    """
    An SB3 logger writing to ``<folder>/logs/attempt_<k>``, ``k`` the number of earlier attempts there, so that
    a training resumed by :func:`train_with_checkpoints` keeps the logs of its earlier starts.
    """
    from stable_baselines3.common.logger import configure

    logs = Path(folder) / "logs"
    attempt = len(list(logs.glob("attempt_*"))) if logs.exists() else 0
    return configure(str(logs / f"attempt_{attempt}"), list(formats))


def discard_checkpoint(folder: str | Path, name: str = "checkpoint") -> None:
    """Remove the checkpoint of a finished training (the zip and its VecNormalize statistics), if any."""
    path = Path(folder) / f"{name}.zip"
    path.unlink(missing_ok=True)
    vecnormalize_path(path).unlink(missing_ok=True)
