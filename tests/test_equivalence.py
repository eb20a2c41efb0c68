"""critic="single" is SB3's PPO: same seed, same env, same parameters and logged losses, bit for bit."""

import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO

ENVS = {
    "pendulum-box": lambda: make_vec_env("Pendulum-v1", n_envs=2, seed=1),
    "toy-box-time-limit": lambda: make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=1, env_kwargs=dict(n_agents=2)),
    "cartpole-discrete": lambda: make_vec_env("CartPole-v1", n_envs=2, seed=1),
    "toy-multidiscrete": lambda: make_vec_env(
        MultiAgentGoalEnv, n_envs=2, seed=1, env_kwargs=dict(n_agents=2, action_type="multi_discrete")
    ),
    "toy-multibinary": lambda: make_vec_env(
        MultiAgentGoalEnv, n_envs=2, seed=1, env_kwargs=dict(n_agents=2, action_type="multi_binary")
    ),
}


def _train(algo_class, make_env, n_updates=4, **kwargs):
    model = algo_class("MlpPolicy", make_env(), n_steps=64, batch_size=32, n_epochs=3, seed=3, **kwargs)
    model.set_logger(configure(None, []))
    logs = []
    for _ in range(n_updates):
        model.learn(64 * model.n_envs, reset_num_timesteps=False)
        logs.append({key: value for key, value in model.logger.name_to_value.items() if key.startswith("train/")})
    return model, logs


@pytest.mark.parametrize("env_name", sorted(ENVS))
@pytest.mark.parametrize(
    "extra", [{}, dict(clip_range_vf=0.2, target_kl=0.02, ent_coef=0.01)], ids=["default", "vfclip-kl-ent"]
)
def test_single_critic_reproduces_sb3_ppo(env_name, extra):
    reference, reference_logs = _train(PPO, ENVS[env_name], **extra)
    model, logs = _train(MultiCriticPPO, ENVS[env_name], critic="single", **extra)

    for (name, expected), (_, actual) in zip(reference.policy.state_dict().items(), model.policy.state_dict().items()):
        assert th.equal(expected, actual), f"parameter {name} differs"
    for expected_log, log in zip(reference_logs, logs):
        assert expected_log.keys() <= log.keys()
        for key, value in expected_log.items():
            assert log[key] == value, f"{key}: PPO {value} != MultiCriticPPO {log[key]}"
    assert reference.num_timesteps == model.num_timesteps
    assert reference._n_updates == model._n_updates


def test_single_critic_on_gsde_matches_sb3_ppo():
    make_env = ENVS["pendulum-box"]
    reference, reference_logs = _train(PPO, make_env, n_updates=2, use_sde=True, sde_sample_freq=4)
    model, logs = _train(MultiCriticPPO, make_env, n_updates=2, critic="single", use_sde=True, sde_sample_freq=4)
    assert th.equal(
        th.nn.utils.parameters_to_vector(reference.policy.parameters()),
        th.nn.utils.parameters_to_vector(model.policy.parameters()),
    )
    assert reference_logs[-1]["train/loss"] == logs[-1]["train/loss"]
