"""Atomic checkpoints and resuming an interrupted training."""

import os
import signal

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common.checkpoints import (
    AtomicCheckpointCallback,
    TrainingInterrupted,
    save_atomically,
    train_with_checkpoints,
    vecnormalize_path,
)

MODEL_KWARGS = dict(policy="MlpPolicy", n_steps=64, batch_size=64, n_epochs=1, seed=0)


class Interrupt(BaseCallback):
    """Raises KeyboardInterrupt once ``at`` steps are reached (a training killed half-way)."""

    def __init__(self, at: int):
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise KeyboardInterrupt
        return True


class CtrlC(BaseCallback):
    """
    Sends this process ``signum`` ``times`` times in a row once ``at`` steps are reached (a user pressing Ctrl-C;
    SIGTERM: ``kill``, or a scheduler stopping the job).
    """

    def __init__(self, at: int, times: int = 1, signum: int = signal.SIGINT):
        super().__init__()
        self.at, self.times, self.signum = at, times, signum

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            for _ in range(self.times):
                os.kill(os.getpid(), self.signum)
            self.times = 0
        return True


def _env():
    return VecNormalize(make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=0), norm_reward=False)


def test_interrupted_training_resumes_to_the_same_step_count(tmp_path):
    total = 1024
    uninterrupted = train_with_checkpoints(
        MultiCriticPPO, _env(), total, tmp_path / "a", save_freq=256, model_kwargs=MODEL_KWARGS
    )

    env = _env()
    with pytest.raises(KeyboardInterrupt):
        train_with_checkpoints(
            MultiCriticPPO, env, total, tmp_path / "b", 256, model_kwargs=MODEL_KWARGS, callback=Interrupt(600)
        )
    checkpoint = MultiCriticPPO.load(tmp_path / "b" / "checkpoint.zip")
    assert 256 <= checkpoint.num_timesteps < 600 and checkpoint.num_timesteps % 128 == 0
    assert vecnormalize_path(tmp_path / "b" / "checkpoint.zip").exists()
    resumed = train_with_checkpoints(MultiCriticPPO, _env(), total, tmp_path / "b", 256, model_kwargs=MODEL_KWARGS)
    assert resumed.num_timesteps == uninterrupted.num_timesteps == total
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["checkpoint.zip", "checkpoint_vecnormalize.pkl"]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_ctrl_c_saves_the_last_update_as_a_checkpoint_that_resumes(tmp_path, signum):
    """Ctrl-C at step 600 (in the rollout from 512): the checkpoint is the model of 512 steps; resumed, it ends at 1024."""
    total, rollout = 1024, 128
    with pytest.raises(TrainingInterrupted, match="checkpoint at 512 steps saved to") as interrupted:
        train_with_checkpoints(
            MultiCriticPPO, _env(), total, tmp_path / "b", 10_000, model_kwargs=MODEL_KWARGS, callback=CtrlC(600, 1, signum)
        )
    assert interrupted.value.num_timesteps == 512 and interrupted.value.path == tmp_path / "b" / "checkpoint.zip"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # Python's own handlers are back
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    checkpoint = MultiCriticPPO.load(tmp_path / "b" / "checkpoint.zip")
    up_to_then = train_with_checkpoints(MultiCriticPPO, _env(), 512, tmp_path / "a", 10_000, model_kwargs=MODEL_KWARGS)
    assert checkpoint.num_timesteps == 512 and checkpoint._n_updates == up_to_then._n_updates == 512 // rollout
    for name, value in up_to_then.policy.state_dict().items():
        assert th.equal(checkpoint.policy.state_dict()[name], value), name
    resumed = train_with_checkpoints(MultiCriticPPO, _env(), total, tmp_path / "b", 10_000, model_kwargs=MODEL_KWARGS)
    assert resumed.num_timesteps == total


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_second_ctrl_c_quits_at_once(tmp_path, signum):
    with pytest.raises(KeyboardInterrupt) as interrupted:
        train_with_checkpoints(
            MultiCriticPPO, _env(), 1024, tmp_path, 10_000, model_kwargs=MODEL_KWARGS, callback=CtrlC(300, 2, signum)
        )
    assert type(interrupted.value) is KeyboardInterrupt and not (tmp_path / "checkpoint.zip").exists()


def test_resume_restores_vec_normalize_statistics(tmp_path):
    env = _env()
    model = MultiCriticPPO(env=env, **MODEL_KWARGS).learn(256)
    save_atomically(model, tmp_path / "checkpoint.zip")
    fresh = _env()
    train_with_checkpoints(MultiCriticPPO, fresh, 256, tmp_path, 256, model_kwargs=MODEL_KWARGS)  # nothing left to train
    # The statistics are the checkpoint's, updated only by the reset that starts every learn().
    assert env.obs_rms.count <= fresh.obs_rms.count <= env.obs_rms.count + 2
    np.testing.assert_allclose(fresh.obs_rms.mean, env.obs_rms.mean, atol=0.02)


def test_a_failed_save_leaves_the_previous_checkpoint_whole(tmp_path, monkeypatch):
    model = MultiCriticPPO(env=_env(), **MODEL_KWARGS).learn(128)
    path = save_atomically(model, tmp_path / "checkpoint.zip")
    before = path.read_bytes()

    def broken_save(self, destination, *args, **kwargs):
        with open(destination, "wb") as file:
            file.write(b"half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(MultiCriticPPO, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        save_atomically(model, path)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == [
        "checkpoint.zip",
        "checkpoint_vecnormalize.pkl",
    ]
    assert MultiCriticPPO.load(path).num_timesteps == 128


def test_bad_save_freq():
    with pytest.raises(ValueError, match="save_freq must be a positive number of steps"):
        AtomicCheckpointCallback("x", 0)
