"""InfoRatesCallback: rates of info keys (the fleets' collisions, at target); BehaviorCloningCallback: the warm start."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from quad_envs import MultiQuadNavEnv, PotentialFieldPolicy
from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common.callbacks import BehaviorCloningCallback, FleetMetricsCallback, InfoRatesCallback


class ScriptedFleet(gym.Wrapper):
    """The toy env (32-step episodes) with a collision at step 5 of every other episode, and agent 0 at target."""

    episodes = -1

    def reset(self, **kwargs):
        self.episodes += 1
        self.t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        info["collided"] = np.array([self.t == 5 and self.episodes % 2 == 0, False])
        info["at_target"] = np.array([True, False])
        return obs, reward, terminated, truncated, info


def test_rates_match_the_scripted_episodes(tmp_path):
    env = make_vec_env(lambda: ScriptedFleet(MultiAgentGoalEnv(n_agents=2)), n_envs=1, seed=0)
    model = MultiCriticPPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = InfoRatesCallback()
    model.learn(256, callback=callback)  # 8 episodes: 4 with a collision
    assert list(callback.rates["collision_rate"]) == [1.0, 0.0] * 4
    rows = (tmp_path / "progress.csv").read_text().splitlines()
    last = dict(zip(rows[0].split(","), rows[-1].split(",")))
    assert float(last["rollout/collision_rate"]) == pytest.approx(0.5)
    assert float(last["rollout/at_target_rate"]) == pytest.approx(0.5)


def test_rates_of_other_info_keys(tmp_path):
    env = make_vec_env(lambda: ScriptedFleet(MultiAgentGoalEnv(n_agents=2)), n_envs=1, seed=0)
    model = MultiCriticPPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = InfoRatesCallback(ever=dict(bump_rate="collided"), at_end=dict(home_rate="at_target", other="absent"))
    model.learn(256, callback=callback)
    assert list(callback.rates["bump_rate"]) == [1.0, 0.0] * 4 and list(callback.rates["home_rate"]) == [0.5] * 8
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"rollout/bump_rate", "rollout/home_rate"} <= set(header)
    assert not {"rollout/collision_rate", "rollout/at_target_rate", "rollout/other"} & set(header)
    assert FleetMetricsCallback is InfoRatesCallback  # the earlier name


def test_logged_on_the_quadcopter_env(tmp_path):
    env = make_vec_env(MultiQuadNavEnv, n_envs=2, seed=0, env_kwargs=dict(n_drones=3, episode_seconds=1.0))
    model = MultiCriticPPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(256, callback=InfoRatesCallback())
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"rollout/collision_rate", "rollout/at_target_rate", "rollout/success_rate", "rollout/similarity"} <= set(header)


def test_rates_from_the_batched_envs_arrays_equal_those_of_the_per_env_infos():
    """On GymnasiumVecEnv the callback reads the step's arrays (no loop over the envs): the same rates as from the
    per-env info dicts, over episodes that end by collisions, crashes and time limits."""
    from sb3_multicritic.common.vec_env import make_vec_env_from_id

    env = make_vec_env_from_id(
        "quad_envs/MultiQuadNav-v0", 16, 0, dict(n_drones=3, episode_seconds=1.0, swap_probability=1.0), "vector_entry_point"
    )
    model = MultiCriticPPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    fast, slow = InfoRatesCallback(), InfoRatesCallback()
    for callback in (fast, slow):
        callback.init_callback(model)
        callback.on_training_start({}, {})
    assert {"collided", "at_target"} <= set(env.array_keys)
    env.reset()
    for _ in range(90):  # straight at the mirrored targets: head-on encounters
        heading = np.array(env.get_attr("targets")) - np.array(env.get_attr("positions"))
        heading /= np.linalg.norm(heading, axis=-1, keepdims=True) + 1e-9
        _, _, dones, infos = env.step(heading.reshape(16, -1).astype(np.float32))
        fast.update_locals(dict(infos=infos, dones=dones))
        slow.update_locals(dict(infos=[dict(info) for info in infos], dones=dones))  # not the env's own: the loop
        assert fast._arrays() is not None and slow._arrays() is None
        fast.on_step(), slow.on_step()
    assert len(fast.rates["collision_rate"]) >= 20 and 0 < np.mean(fast.rates["collision_rate"]) < 1
    for name in ("collision_rate", "at_target_rate"):
        assert list(fast.rates[name]) == list(slow.rates[name])
    np.testing.assert_array_equal(fast._seen["collision_rate"], slow._seen["collision_rate"])


def _nav_model(n_envs: int = 2) -> MultiCriticPPO:
    env = make_vec_env(MultiQuadNavEnv, n_envs=n_envs, seed=0, env_kwargs=dict(n_drones=2, observe_neighbors=1))
    return MultiCriticPPO(
        "MlpPolicy",
        env,
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        seed=0,
        policy_kwargs=dict(shared_actor=True, net_arch=dict(pi=[64, 64], vf=[32])),
    )


def _expert_gap(model: MultiCriticPPO, episodes: int = 3) -> float:
    """Mean squared difference between the model's deterministic action and the scripted fleet's, on its states."""
    env = MultiQuadNavEnv(n_drones=2, observe_neighbors=1)
    expert, gaps = PotentialFieldPolicy(env), []
    for episode in range(episodes):
        obs, _ = env.reset(seed=100 + episode)
        for _ in range(60):
            action = expert.predict(obs)[0]
            gaps.append(np.mean((model.predict(obs, deterministic=True)[0] - action) ** 2))
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    return float(np.mean(gaps))


def test_behavior_cloning_fits_the_expert_and_leaves_the_critics(tmp_path):
    model = _nav_model()
    model.set_logger(configure(str(tmp_path), ["csv"]))
    before, critics = _expert_gap(model), [p.detach().clone() for p in model.policy.value_net.parameters()]
    callback = BehaviorCloningCallback(expert_steps=1999, n_epochs=40, log_std=-1.0)
    model.learn(0, callback=callback)  # the warm start alone
    assert callback.cloned_steps == 2000  # 1000 steps of the 2 envs
    assert callback.losses[-1] < 0.2 * callback.losses[0]
    after = _expert_gap(model)
    assert after < 0.2 * before, (before, after)
    assert th.all(model.policy.log_std == -1.0)
    assert all(th.equal(p, q) for p, q in zip(model.policy.value_net.parameters(), critics))
    assert model.num_timesteps == 0  # the expert's steps are not PPO's


def test_behavior_cloning_then_ppo_and_no_second_cloning(tmp_path):
    model = _nav_model()
    callback = BehaviorCloningCallback(expert_steps=256, n_epochs=2)
    model.learn(128, callback=callback)
    assert callback.cloned_steps == 256 and model.num_timesteps == 128 and model._n_updates == 1
    model.save(tmp_path / "model.zip")
    loaded = MultiCriticPPO.load(tmp_path / "model.zip", env=model.get_env())
    actor = [p.detach().clone() for p in loaded.policy.action_net.parameters()]
    loaded.learn(0, callback=callback)  # a trained model (loaded or resumed) is not cloned again
    assert callback.cloned_steps == 0
    assert all(th.equal(p, q) for p, q in zip(loaded.policy.action_net.parameters(), actor))


def test_behavior_cloning_bad_input():
    env = make_vec_env(MultiAgentGoalEnv, n_envs=1, seed=0)
    model = MultiCriticPPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0)
    with pytest.raises(ValueError, match=r"the training env has no method 'scripted_action'"):
        model.learn(0, callback=BehaviorCloningCallback(expert_steps=16))
    with pytest.raises(ValueError, match=r"expert_steps must be an integer >= 1, got 0"):
        BehaviorCloningCallback(expert_steps=0)
    with pytest.raises(ValueError, match=r"noise_std >= 0"):
        BehaviorCloningCallback(noise_std=-0.1)


def test_value_warmup_freezes_the_actor_for_its_steps():
    class Snapshot(BaseCallback):
        def _on_training_start(self):
            self.actor = [p.detach().clone() for p in cloning._actor_parameters()]
            self.critics = [p.detach().clone() for p in self.model.policy.value_net.parameters()]

        def _on_step(self):
            return True

    model = _nav_model()  # rollouts of 2 x 64 steps
    cloning, snapshot = BehaviorCloningCallback(expert_steps=64, n_epochs=1, value_warmup_steps=128), Snapshot()
    model.learn(128, callback=[cloning, snapshot])  # the cloning, then one update within the warm-up
    assert cloning.cloned_steps == 64 and model._n_updates == 1
    assert all(th.equal(p, q) for p, q in zip(cloning._actor_parameters(), snapshot.actor))
    assert not all(th.equal(p, q) for p, q in zip(model.policy.value_net.parameters(), snapshot.critics))
    assert all(p.requires_grad for p in model.policy.parameters())  # restored at the end of training
    model.learn(128, callback=cloning, reset_num_timesteps=False)  # past it: the actor trains too
    assert cloning.cloned_steps == 0
    assert not any(th.equal(p, q) for p, q in zip(cloning._actor_parameters(), snapshot.actor))


def test_a_model_resumed_inside_the_value_warmup_keeps_its_actor_frozen_to_the_same_step(tmp_path):
    model = _nav_model()  # rollouts of 2 x 64 steps
    model.learn(128, callback=BehaviorCloningCallback(expert_steps=64, n_epochs=1, value_warmup_steps=384))
    model.save(tmp_path / "checkpoint.zip")  # as a checkpoint taken inside the warm-up
    resumed = MultiCriticPPO.load(tmp_path / "checkpoint.zip", env=model.get_env())
    assert resumed.value_warmup_until == 384
    cloning = BehaviorCloningCallback(expert_steps=64, n_epochs=1, value_warmup_steps=384)
    cloning.model = resumed
    clone = [p.detach().clone() for p in cloning._actor_parameters()]
    resumed.learn(256, callback=cloning, reset_num_timesteps=False)  # steps 128-384: still inside the warm-up
    assert cloning.cloned_steps == 0 and resumed.num_timesteps == 384
    assert all(th.equal(p, q) for p, q in zip(cloning._actor_parameters(), clone))
    resumed.learn(128, callback=cloning, reset_num_timesteps=False)  # past it: the actor trains
    assert not any(th.equal(p, q) for p, q in zip(cloning._actor_parameters(), clone))


def test_behavior_cloning_through_subprocesses_and_vecnormalize():
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

    env = VecNormalize(
        make_vec_env(MultiQuadNavEnv, n_envs=2, seed=0, env_kwargs=dict(n_drones=2), vec_env_cls=SubprocVecEnv),
        norm_reward=False,
    )
    try:
        model = MultiCriticPPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0)
        callback = BehaviorCloningCallback(expert_steps=64, n_epochs=1)
        seen = env.obs_rms.count
        model.learn(0, callback=callback)
        assert callback.cloned_steps == 64 and env.obs_rms.count == pytest.approx(
            seen + 2 + 64
        )  # the reset, then the expert's steps
    finally:
        env.close()
