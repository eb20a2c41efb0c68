"""Value normalization (``normalize_value``): its statistics by hand, invariance to the reward's scale, save/load and
resume, and nothing changed without it."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common.value_norm import ValueNormalizer

CRITICS = ["single", "hybrid", "multi"]


def test_the_statistics_are_the_mean_and_variance_of_every_target_seen_where_its_agent_was_alive():
    rng = np.random.default_rng(0)
    batches = [rng.normal(5.0, 3.0, (50, 3)) * [1, 10, 100] for _ in range(4)]
    masks = [rng.random((50, 3)) > 0.3 for _ in range(4)]
    masks[2][:, 1] = False  # output 1 unseen in one batch: its statistics stay
    normalizer = ValueNormalizer(3)
    assert th.equal(normalizer.normalize(th.ones(2, 3)), th.ones(2, 3) / np.float32(np.sqrt(1 + 1e-8)))  # identity
    for batch, mask in zip(batches, masks):
        normalizer.update(th.as_tensor(batch), th.as_tensor(mask))
    for i in range(3):
        seen = np.concatenate([batch[mask[:, i], i] for batch, mask in zip(batches, masks)])
        assert normalizer.count[i].item() == len(seen)
        assert normalizer.mean[i].item() == pytest.approx(seen.mean(), rel=1e-12)
        assert normalizer.var[i].item() == pytest.approx(seen.var(), rel=1e-10)  # population variance, as MAPPO's
    values = th.as_tensor(rng.normal(size=(7, 3)), dtype=th.float32)
    assert th.allclose(normalizer.denormalize(normalizer.normalize(values)), values, rtol=1e-5, atol=1e-4)


def _train(critic: str, scale: float, normalize_value: bool, steps: int) -> tuple[MultiCriticPPO, dict]:
    env_kwargs = dict(n_agents=2, reward_scales=[4.0 * scale, 1.0 * scale])
    env = make_vec_env(MultiAgentGoalEnv, n_envs=4, seed=0, env_kwargs=env_kwargs)
    model = MultiCriticPPO(
        "MlpPolicy", env, critic=critic, n_steps=128, batch_size=128, seed=0, normalize_value=normalize_value
    )
    model.set_logger(configure(None, []))
    model.learn(steps)
    return model, dict(model.logger.name_to_value)


def _unscaled_return(model: MultiCriticPPO, episodes: int = 40) -> float:
    env = MultiAgentGoalEnv(n_agents=2, reward_scales=[4.0, 1.0])
    total = 0.0
    for episode in range(episodes):
        obs, _ = env.reset(seed=1000 + episode)
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(model.predict(obs, deterministic=True)[0])
            total += reward
            done = terminated or truncated
    return total / episodes


@pytest.mark.parametrize("critic", CRITICS)
def test_a_thousand_times_larger_reward_changes_neither_the_value_loss_nor_the_policy_learned(critic):
    plain, plain_logs = _train(critic, 1.0, True, 16_000)
    scaled, scaled_logs = _train(critic, 1000.0, True, 16_000)
    ratio = scaled_logs["train/value_loss"] / plain_logs["train/value_loss"]
    assert 0.1 < ratio < 10, (plain_logs["train/value_loss"], scaled_logs["train/value_loss"])
    assert scaled_logs["train/value_norm_std"] == pytest.approx(1000 * plain_logs["train/value_norm_std"], rel=0.5)
    random_return = -34.0 * 5 / 2  # about -34 per unit weight for a random policy (test_learning), weights 4 and 1
    returns = _unscaled_return(plain), _unscaled_return(scaled)
    gain = returns[0] - random_return
    assert gain > 0 and abs(returns[1] - returns[0]) < 0.1 * gain, returns
    # Without normalization the value loss grows with the square of the scale.
    _, unnormalized = _train(critic, 1.0, False, 512)
    _, unnormalized_scaled = _train(critic, 1000.0, False, 512)
    assert unnormalized_scaled["train/value_loss"] / unnormalized["train/value_loss"] > 1e4


@pytest.mark.parametrize("critic", CRITICS)
def test_save_load_and_resume_keep_the_statistics_exactly(critic, tmp_path):
    model, _ = _train(critic, 1.0, True, 1024)
    normalizer = model.policy.value_normalizer
    assert normalizer is not None and normalizer.count.min().item() > 0
    model.save(tmp_path / "model.zip")
    loaded = MultiCriticPPO.load(tmp_path / "model.zip", env=model.get_env())
    for name in ("mean", "var", "count"):
        assert th.equal(getattr(loaded.policy.value_normalizer, name), getattr(normalizer, name))
    obs = th.as_tensor(model.get_env().reset(), dtype=th.float32)
    with th.no_grad():
        assert th.equal(loaded.policy.predict_values(obs), model.policy.predict_values(obs))
    before = loaded.policy.value_normalizer.count.clone()
    loaded.learn(512, reset_num_timesteps=False)  # resume: the statistics go on from the saved ones
    assert th.all(loaded.policy.value_normalizer.count == before + 512)


def test_without_it_nothing_changes():
    model = MultiCriticPPO("MlpPolicy", make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=0), critic="multi", seed=0)
    assert model.policy.value_normalizer is None and "normalize_value" not in model.policy_kwargs
    assert not any("value_normalizer" in key for key in model.policy.state_dict())


def test_it_needs_a_multi_critic_policy_and_one_setting():
    from stable_baselines3.common.policies import ActorCriticPolicy

    env = make_vec_env(MultiAgentGoalEnv, n_envs=1, seed=0)
    with pytest.raises(TypeError, match="normalize_value=True needs a MultiCriticPolicy"):
        MultiCriticPPO(ActorCriticPolicy, env, critic="single", normalize_value=True)
    with pytest.raises(ValueError, match="disagree: pass normalize_value to MultiCriticPPO only"):
        MultiCriticPPO("MlpPolicy", env, policy_kwargs=dict(normalize_value=True))
