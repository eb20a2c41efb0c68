"""Atomic checkpoints and resuming an interrupted training."""

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common.checkpoints import (
    AtomicCheckpointCallback,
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
