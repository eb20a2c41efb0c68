"""Saving, loading, resuming, and the VecEnv setups of SB3 users."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPolicy, MultiCriticPPO

ENV_KWARGS = dict(n_agents=3)


def _env(n_envs=2, **kwargs):
    return make_vec_env(MultiAgentGoalEnv, n_envs=n_envs, seed=0, env_kwargs={**ENV_KWARGS, **kwargs})


@pytest.mark.parametrize(("critic", "ratio"), [("single", None), ("hybrid", "per_agent"), ("multi", None)])
def test_save_load_predicts_the_same_and_restores_arguments(tmp_path, critic, ratio):
    model = MultiCriticPPO(
        "MlpPolicy",
        _env(),
        critic=critic,
        ratio=ratio,
        n_steps=32,
        batch_size=32,
        n_epochs=2,
        seed=0,
        policy_kwargs=dict(critic_net_arch=[32, 16] if critic != "hybrid" else [24]),
    )
    model.learn(128)
    model.save(tmp_path / "model")
    loaded = MultiCriticPPO.load(tmp_path / "model", env=None)

    obs = _env().reset()
    for deterministic in (True, False):
        th.manual_seed(7)
        expected = model.predict(obs, deterministic=deterministic)[0]
        th.manual_seed(7)
        np.testing.assert_array_equal(loaded.predict(obs, deterministic=deterministic)[0], expected)
    for name in ("critic", "ratio", "action_groups", "n_critics", "reward_key"):
        assert getattr(loaded, name) == getattr(model, name), name
    assert loaded.policy.critic == critic and loaded.policy.n_critics == 3
    assert loaded.policy.critic_net_arch == model.policy.critic_net_arch
    assert loaded.num_timesteps == model.num_timesteps

    loaded.set_env(_env())
    loaded.learn(64, reset_num_timesteps=False)
    assert loaded.num_timesteps == model.num_timesteps + 64


@pytest.mark.parametrize("critic", ["single", "multi"])
def test_a_zip_of_an_earlier_release_loads_and_trains(tmp_path, critic):
    """Earlier releases saved the buffer's sizes as n_critics (values per state) and n_agents (alive columns)."""
    model = MultiCriticPPO("MlpPolicy", _env(), critic=critic, n_steps=16, batch_size=32, n_epochs=1, seed=0)
    model.rollout_buffer_kwargs = {"n_critics": model.n_value_outputs, "n_agents": 3, "n_log_probs": 1}
    model.save(tmp_path / "old")
    loaded = MultiCriticPPO.load(tmp_path / "old", env=_env())
    buffer = loaded.rollout_buffer
    assert (buffer.n_values, buffer.n_critics) == (1 if critic == "single" else 3, 3) and loaded.n_critics == 3
    loaded.learn(32)


def test_learn_continues_without_reset():
    model = MultiCriticPPO("MlpPolicy", _env(), n_steps=16, batch_size=32, n_epochs=1, seed=0)
    model.learn(64)
    updates = model._n_updates
    model.learn(64, reset_num_timesteps=False)
    assert model.num_timesteps == 128 and model._n_updates == 2 * updates


@pytest.mark.parametrize("critic_net_arch", [[32, 32], [[16], [32, 8], [8, 8, 8]]], ids=["ensemble", "list"])
def test_standalone_policy_save_load(tmp_path, critic_net_arch):
    model = MultiCriticPPO(
        "MlpPolicy",
        _env(),
        critic="multi",
        n_steps=16,
        batch_size=32,
        seed=0,
        policy_kwargs=dict(critic_net_arch=critic_net_arch),
    )
    model.policy.save(tmp_path / "policy.pth")
    policy = MultiCriticPolicy.load(tmp_path / "policy.pth")
    assert policy.critic == "multi" and policy.n_critics == 3 and policy.critic_net_arch == critic_net_arch
    obs = th.as_tensor(_env().reset())
    with th.no_grad():
        np.testing.assert_array_equal(policy.predict_values(obs).numpy(), model.policy.predict_values(obs).numpy())
    np.testing.assert_array_equal(
        policy.predict(obs.numpy(), deterministic=True)[0], model.predict(obs.numpy(), deterministic=True)[0]
    )


def test_trains_with_subproc_vec_env_and_vec_normalize_obs():
    env = VecNormalize(
        make_vec_env(MultiAgentGoalEnv, n_envs=3, seed=0, env_kwargs=ENV_KWARGS, vec_env_cls=SubprocVecEnv),
        norm_obs=True,
        norm_reward=False,
    )
    try:
        model = MultiCriticPPO("MlpPolicy", env, critic="multi", n_steps=32, batch_size=48, n_epochs=1, seed=0)
        model.learn(192)
        assert model.num_timesteps == 192
        assert len(model.ep_vector_buffer) > 0 and model.ep_vector_buffer[0].shape == (3,)
    finally:
        env.close()


def test_vec_normalize_reward_is_refused_for_vector_critics_but_fine_for_single():
    env = VecNormalize(_env(), norm_reward=True)
    with pytest.raises(ValueError, match="norm_reward"):
        MultiCriticPPO("MlpPolicy", env, critic="multi")
    model = MultiCriticPPO("MlpPolicy", env, critic="single", n_steps=16, batch_size=32)
    model.learn(32)
    loaded_env_model = MultiCriticPPO("MlpPolicy", _env(), critic="hybrid", n_steps=16, batch_size=32)
    with pytest.raises(ValueError, match="norm_reward"):
        loaded_env_model.set_env(env)


def test_logs_per_component_keys(tmp_path):
    from stable_baselines3.common.logger import configure

    model = MultiCriticPPO("MlpPolicy", _env(), critic="multi", n_steps=64, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(256)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in (
        [
            "rollout/ep_rew_mean",
            "rollout/aggregated_reward",
            "rollout/similarity",
            "train/value_loss",
            "train/policy_gradient_loss",
            "train/approx_kl",
        ]
        + [f"rollout/ep_rew_{i}_mean" for i in range(3)]
        + [f"train/value_loss_{i}" for i in range(3)]
        + [f"train/explained_variance_{i}" for i in range(3)]
    ):
        assert key in header, key
    # The aggregated reward is the scalar episode return of SB3's Monitor.
    monitor_mean = np.mean([info["r"] for info in model.ep_info_buffer])
    assert np.mean(np.stack(model.ep_vector_buffer).sum(axis=1)) == pytest.approx(monitor_mean, rel=1e-4)
