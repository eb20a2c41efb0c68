"""Critic modules, per-dimension log-probabilities and the observation/action spaces the policy supports."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import make_proba_distribution
from stable_baselines3.common.env_util import make_vec_env
from torch import nn

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common import policies
from sb3_multicritic.common.activations import Bfloat16Tanh
from sb3_multicritic.common.distributions import AgentwiseStateDependentNoiseDistribution, log_prob_per_dim, n_action_dims
from sb3_multicritic.common.policies import (
    AgentwiseMLP,
    CriticList,
    EnsembleCritic,
    MultiCriticPolicy,
    NeighborSetMLP,
    native_bfloat16,
)
from sb3_multicritic.common.vec_env import make_vec_env_from_id


@pytest.mark.parametrize("net_arch", [[16, 8], [16], [], [8, 8, 8]])
def test_ensemble_critic_equals_independent_mlps(net_arch):
    th.manual_seed(0)
    ensemble = EnsembleCritic(5, 7, net_arch, nn.Tanh)
    ensemble.reset_parameters(hidden_gain=np.sqrt(2), output_gain=1.0)
    features = th.randn(11, 7)
    out = ensemble(features)
    assert out.shape == (11, 5)
    for member in range(5):
        hidden = features
        layers = ensemble.member_layers(member)
        for index, (weight, bias) in enumerate(layers):
            hidden = hidden @ weight + bias
            if index < len(layers) - 1:
                hidden = th.tanh(hidden)
        th.testing.assert_close(out[:, member], hidden[:, 0])
    if net_arch:  # orthogonal init per member: W W^T = gain^2 I on the smaller side
        first = ensemble.member_layers(2)[0][0]
        th.testing.assert_close(first @ first.T, 2.0 * th.eye(7), atol=1e-5, rtol=1e-5)
    last = ensemble.member_layers(1)[-1][0]
    assert last.norm().item() == pytest.approx(1.0, rel=1e-5)


@pytest.mark.parametrize("net_arch", [[16, 8], []])
def test_ensemble_critic_gradients_equal_those_of_independent_linear_modules(net_arch):
    """The batched ensemble against k nn.Linear stacks run one by one: values and every gradient within 1e-6."""
    th.manual_seed(0)
    ensemble = EnsembleCritic(4, 7, net_arch, nn.Tanh)
    reference = []
    for member in range(4):
        modules = []
        for weight, bias in ensemble.member_layers(member):
            linear = nn.Linear(*weight.shape)
            with th.no_grad():
                linear.weight.copy_(weight.T)
                linear.bias.copy_(bias)
            modules += [linear, nn.Tanh()]
        reference.append(nn.Sequential(*modules[:-1]))
    features, returns = th.randn(33, 7), th.randn(33, 4)
    mask = (th.rand(33, 4) > 0.3).float()  # per-critic alive masks, as the value loss applies them
    values = ensemble(features)
    ((values - returns) ** 2 * mask).sum().backward()
    expected = th.cat([critic(features) for critic in reference], dim=1)
    ((expected - returns) ** 2 * mask).sum().backward()
    th.testing.assert_close(values, expected, atol=1e-6, rtol=1e-6)
    for member, critic in enumerate(reference):
        linears = [module for module in critic if isinstance(module, nn.Linear)]
        grads = [(w.grad[member], b.grad[member, 0]) for w, b in zip(ensemble.weights, ensemble.biases)]
        grads.append((ensemble.output_weight.grad[member].unsqueeze(1), ensemble.output_bias.grad[member : member + 1]))
        for linear, (weight_grad, bias_grad) in zip(linears, grads, strict=True):
            th.testing.assert_close(weight_grad, linear.weight.grad.T, atol=1e-6, rtol=1e-6)
            th.testing.assert_close(bias_grad, linear.bias.grad, atol=1e-6, rtol=1e-6)


def member_grad_norms(ensemble: EnsembleCritic, member: int) -> list[float]:
    """Gradient norm of each layer's weight of one member of the ensemble."""
    return [
        *(weight.grad[member].norm().item() for weight in ensemble.weights),
        ensemble.output_weight.grad[member].norm().item(),
    ]


def test_ensemble_members_train_independently():
    ensemble = EnsembleCritic(3, 4, [8, 8], nn.ReLU)
    ensemble(th.randn(6, 4))[:, 1].sum().backward()
    for member in range(3):
        norms = member_grad_norms(ensemble, member)
        assert all((norm > 0) == (member == 1) for norm in norms), (member, norms)


def test_critic_list_has_one_network_per_architecture():
    critics = CriticList(4, [[8], [16, 4]], nn.Tanh)
    assert critics(th.randn(3, 4)).shape == (3, 2)
    assert [len(critic) for critic in critics.critics] == [3, 5]


@pytest.mark.parametrize(
    ("critic", "critic_net_arch", "value_net_type"),
    [
        ("single", None, nn.Linear),
        ("hybrid", None, nn.Linear),
        ("multi", None, EnsembleCritic),
        ("multi", [[8], [16], [4, 4]], CriticList),
    ],
)
def test_policy_critic_modes(critic, critic_net_arch, value_net_type):
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=3))
    model = MultiCriticPPO("MlpPolicy", env, critic=critic, policy_kwargs=dict(critic_net_arch=critic_net_arch))
    assert isinstance(model.policy.value_net, value_net_type)
    values = model.policy.predict_values(th.as_tensor(env.reset()))
    assert values.shape == (2, 1 if critic == "single" else 3)
    if critic == "multi":
        assert model.policy.mlp_extractor.latent_dim_vf == model.policy.features_dim  # critics sit on the features


def test_multi_critic_mode_trains_each_critic_on_its_own_reward_only():
    """A gradient of critic 0's value loss reaches no parameter of the other critics."""
    env = make_vec_env(MultiAgentGoalEnv, n_envs=1, env_kwargs=dict(n_agents=2))
    model = MultiCriticPPO("MlpPolicy", env, critic="multi")
    values = model.policy.predict_values(th.randn(5, 8))
    values[:, 0].pow(2).mean().backward()
    assert all(norm > 0 for norm in member_grad_norms(model.policy.value_net, 0))
    assert all(norm == 0 for norm in member_grad_norms(model.policy.value_net, 1))


def shared_actor_model(n_agents: int, critic: str = "multi") -> MultiCriticPPO:
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=n_agents))
    return MultiCriticPPO(
        "MlpPolicy",
        env,
        critic=critic,
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        seed=0,
        policy_kwargs=dict(shared_actor=True, net_arch=dict(pi=[16, 16], vf=[8])),
    )


def actor_parameter_count(policy) -> int:
    modules = (policy.mlp_extractor.policy_net, policy.action_net)
    return sum(parameter.numel() for module in modules for parameter in module.parameters())


@pytest.mark.parametrize("critic", ["single", "hybrid", "multi"])
def test_shared_actor_is_one_network_applied_to_each_agent_slot(critic):
    """Permuting the agents' observation slots permutes their mean actions; agent 0's action ignores agent 1's slot."""
    model = shared_actor_model(3, critic)
    assert isinstance(model.policy.mlp_extractor.policy_net, AgentwiseMLP)
    obs = th.randn(5, 12, requires_grad=True)  # 3 agents x (position, vector to goal)
    mean = model.policy.get_distribution(obs).distribution.mean
    permutation = [2, 0, 1]
    permuted_obs = obs.reshape(5, 3, 4)[:, permutation].reshape(5, 12)
    permuted_mean = model.policy.get_distribution(permuted_obs).distribution.mean
    th.testing.assert_close(permuted_mean.reshape(5, 3, 2), mean.reshape(5, 3, 2)[:, permutation])
    mean[:, 0:2].sum().backward()
    assert obs.grad[:, 0:4].abs().sum() > 0 and obs.grad[:, 4:].abs().sum() == 0
    assert actor_parameter_count(model.policy) == actor_parameter_count(shared_actor_model(6, critic).policy)


def test_shared_actor_trains_saves_and_loads(tmp_path):
    model = shared_actor_model(2)
    model.learn(64)
    model.save(tmp_path / "model.zip")
    loaded = MultiCriticPPO.load(tmp_path / "model.zip")
    assert loaded.policy.shared_actor
    obs = np.random.default_rng(0).uniform(-1, 1, (4, 8)).astype(np.float32)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("full_std", [True, False])
def test_shared_actor_gsde_perturbs_the_shared_action_head(full_std):
    """Agent i's noise is its own latent times one exploration matrix: permuting the agents permutes the actions."""
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=3))
    model = MultiCriticPPO(
        "MlpPolicy",
        env,
        critic="multi",
        use_sde=True,
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        seed=0,
        policy_kwargs=dict(shared_actor=True, full_std=full_std, net_arch=dict(pi=[16, 16], vf=[8])),
    )
    policy = model.policy
    assert isinstance(policy.action_dist, AgentwiseStateDependentNoiseDistribution)
    assert tuple(policy.log_std.shape) == (16, 2 if full_std else 1)
    policy.reset_noise(1)
    obs = th.randn(5, 12)
    permutation = [2, 0, 1]
    permuted_obs = obs.reshape(5, 3, 4)[:, permutation].reshape(5, 12)
    with th.no_grad():
        actions = policy.get_distribution(obs).get_actions()
        permuted_actions = policy.get_distribution(permuted_obs).get_actions()
        th.testing.assert_close(permuted_actions.reshape(5, 3, 2), actions.reshape(5, 3, 2)[:, permutation])
        # The Gaussian's variance, by hand: agent i's latent squared times the std squared.
        distribution = policy.get_distribution(obs)
        latent = policy.mlp_extractor.forward_actor(obs).reshape(5, 3, 16)
        std = th.exp(policy.log_std).expand(16, 2)
        th.testing.assert_close(distribution.distribution.variance, (latent**2 @ std**2).reshape(5, 6) + 1e-6)
        assert not th.allclose(actions, distribution.distribution.mean)
    th.testing.assert_close(log_prob_per_dim(distribution, actions).sum(dim=1), distribution.log_prob(actions))


def test_shared_actor_gsde_trains_saves_and_loads(tmp_path):
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2))
    model = MultiCriticPPO(
        "MlpPolicy",
        env,
        critic="multi",
        use_sde=True,
        sde_sample_freq=4,
        n_steps=32,
        batch_size=32,
        n_epochs=2,
        seed=0,
        policy_kwargs=dict(shared_actor=True, net_arch=dict(pi=[16], vf=[8])),
    )
    log_std = model.policy.log_std.detach().clone()
    model.learn(64)
    assert np.isfinite(model.logger.name_to_value["train/loss"]) and not th.equal(model.policy.log_std, log_std)
    model.save(tmp_path / "model.zip")
    loaded = MultiCriticPPO.load(tmp_path / "model.zip")
    th.testing.assert_close(loaded.policy.log_std, model.policy.log_std)
    obs = np.random.default_rng(0).uniform(-1, 1, (4, 8)).astype(np.float32)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("pooling", ["max", "mean", "sum"])
def test_neighbor_set_mlp_pools_one_item_encoder_by_hand(pooling):
    """Agent slot = own features, then items: the output is net(own, pool(encoder(item))), computed by hand."""
    th.manual_seed(0)
    actor = NeighborSetMLP(
        2, 3 + 3 * 2, own_dim=3, item_dim=2, encoder_arch=[8, 5], pooling=pooling, net_arch=[7], activation_fn=nn.Tanh
    )
    assert actor.n_items == 3 and actor.out_dim == 7
    inputs = th.randn(4, 2 * 9)
    expected = []
    for agent in range(2):
        slot = inputs[:, 9 * agent : 9 * (agent + 1)]
        encodings = th.stack([actor.encoder(slot[:, 3 + 2 * item : 5 + 2 * item]) for item in range(3)])
        pooled = {"max": encodings.max(dim=0).values, "mean": encodings.mean(dim=0), "sum": encodings.sum(dim=0)}[pooling]
        expected.append(actor.net(th.cat([slot[:, :3], pooled], dim=1)))
    th.testing.assert_close(actor(inputs), th.cat(expected, dim=1))


def neighbor_encoder_model(env, **encoder) -> MultiCriticPPO:
    return MultiCriticPPO(
        "MlpPolicy",
        env,
        critic="multi",
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        seed=0,
        policy_kwargs=dict(shared_actor=True, neighbor_encoder=encoder, net_arch=dict(pi=[16], vf=[8])),
    )


def test_neighbor_encoder_ignores_the_order_of_an_agents_neighbors():
    """Permuting the nearest-neighbour items inside a drone's slot leaves every mean action unchanged; permuting
    the drones' slots permutes their actions."""
    env = make_vec_env_from_id(
        "quad_envs/MultiQuadNav-v0",
        2,
        env_kwargs=dict(n_drones=3, observe_neighbors=2),
        vectorization_mode="vector_entry_point",
    )
    model = neighbor_encoder_model(env, own_dim=15, item_dim=6, net_arch=[16])
    assert isinstance(model.policy.mlp_extractor.policy_net, NeighborSetMLP)
    obs = th.as_tensor(env.reset()).repeat(3, 1) + 0.1 * th.randn(6, 3 * 27)
    mean = model.policy.get_distribution(obs).distribution.mean
    slots = obs.reshape(6, 3, 27)
    swapped = th.cat([slots[..., :15], slots[..., 21:27], slots[..., 15:21]], dim=-1).reshape(6, 81)
    th.testing.assert_close(model.policy.get_distribution(swapped).distribution.mean, mean)
    permutation = [1, 2, 0]
    permuted = model.policy.get_distribution(slots[:, permutation].reshape(6, 81)).distribution.mean
    th.testing.assert_close(permuted.reshape(6, 3, 3), mean.reshape(6, 3, 3)[:, permutation])
    assert not th.allclose(mean.reshape(6, 3, 3)[:, 0], mean.reshape(6, 3, 3)[:, 1])


def test_neighbor_encoder_trains_saves_and_loads(tmp_path):
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2))
    model = neighbor_encoder_model(env, own_dim=0, item_dim=2, pooling="mean")
    model.learn(64)
    model.save(tmp_path / "model.zip")
    loaded = MultiCriticPPO.load(tmp_path / "model.zip")
    assert loaded.policy.neighbor_encoder == dict(own_dim=0, item_dim=2, net_arch=[64], pooling="mean")
    assert isinstance(loaded.policy.mlp_extractor.policy_net, NeighborSetMLP)
    obs = np.random.default_rng(0).uniform(-1, 1, (4, 8)).astype(np.float32)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize(
    ("policy_kwargs", "message"),
    [
        (dict(neighbor_encoder=dict(own_dim=2, item_dim=2)), "needs shared_actor=True"),
        (dict(shared_actor=True, neighbor_encoder=dict(own_dim=2)), r"missing keys \['item_dim'\]"),
        (dict(shared_actor=True, neighbor_encoder=dict(own_dim=2, item_dim=2, size=3)), r"unknown keys \['size'\]"),
        (dict(shared_actor=True, neighbor_encoder=dict(own_dim=1, item_dim=2)), "slot of 4 values does not split"),
        (dict(shared_actor=True, neighbor_encoder=dict(own_dim=4, item_dim=2)), "slot of 4 values does not split"),
        (dict(shared_actor=True, neighbor_encoder=dict(own_dim=2, item_dim=2, pooling="min")), "unknown pooling 'min'"),
        (dict(shared_actor=True, neighbor_encoder=dict(own_dim=2, item_dim=2, net_arch=[])), "at least one layer"),
    ],
)
def test_neighbor_encoder_refuses_bad_settings(policy_kwargs, message):
    with pytest.raises(ValueError, match=message):
        MultiCriticPolicy(
            spaces.Box(-1, 1, (8,)), spaces.Box(-1, 1, (4,)), lambda _: 3e-4, critic="multi", n_critics=2, **policy_kwargs
        )


@pytest.mark.parametrize(
    ("observation_space", "action_space", "n_critics", "message"),
    [
        (spaces.Box(-1, 1, (7,)), spaces.Box(-1, 1, (4,)), 2, "observation has 7 values, which do not split into 2"),
        (spaces.Box(-1, 1, (8,)), spaces.Box(-1, 1, (3,)), 2, "action has 3 values, which do not split into 2"),
        (spaces.Box(-1, 1, (8,)), spaces.MultiDiscrete([3, 3]), 2, "needs a Box action space"),
        (spaces.Box(-1, 1, (8,)), spaces.Box(-1, 1, (4,)), 1, "at least 2 agents"),
    ],
)
def test_shared_actor_refuses_spaces_without_equal_agent_slots(observation_space, action_space, n_critics, message):
    with pytest.raises(ValueError, match=message):
        MultiCriticPolicy(
            observation_space, action_space, lambda _: 3e-4, critic="multi", n_critics=n_critics, shared_actor=True
        )


SPACES = {
    "box": spaces.Box(-1, 1, (6,)),
    "discrete": spaces.Discrete(4),
    "multi_discrete": spaces.MultiDiscrete([3, 2, 4]),
    "multi_binary": spaces.MultiBinary(5),
}


@pytest.mark.parametrize("name", sorted(SPACES))
def test_per_dim_log_prob_sums_to_the_joint_one(name):
    space = SPACES[name]
    space.seed(0)
    distribution = make_proba_distribution(space)
    latent = 8
    net = distribution.proba_distribution_net(latent_dim=latent)
    action_net = net[0] if isinstance(net, tuple) else net
    logits = action_net(th.randn(10, latent))
    if name == "box":
        distribution.proba_distribution(logits, net[1])
    else:
        distribution.proba_distribution(logits)
    actions = distribution.sample()
    per_dim = log_prob_per_dim(distribution, actions)
    assert per_dim.shape == (10, n_action_dims(space))
    th.testing.assert_close(per_dim.sum(dim=1), distribution.log_prob(actions))


@pytest.mark.parametrize("squash_output", [False, True])
def test_per_dim_log_prob_with_gsde(squash_output):
    distribution = make_proba_distribution(
        spaces.Box(-1, 1, (4,)), use_sde=True, dist_kwargs=dict(squash_output=squash_output)
    )
    action_net, log_std = distribution.proba_distribution_net(latent_dim=6)
    distribution.sample_weights(log_std, batch_size=3)
    latent = th.randn(3, 6)
    distribution.proba_distribution(action_net(latent), log_std, latent)
    actions = distribution.sample()
    th.testing.assert_close(log_prob_per_dim(distribution, actions).sum(dim=1), distribution.log_prob(actions))


@pytest.mark.parametrize("action_type", ["box", "multi_discrete", "multi_binary"])
@pytest.mark.parametrize("ratio", ["joint", "per_agent", "per_dim"])
def test_trains_on_every_action_space_and_ratio(action_type, ratio):
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2, action_type=action_type))
    model = MultiCriticPPO("MlpPolicy", env, critic="multi", ratio=ratio, n_steps=32, batch_size=32, n_epochs=2)
    model.learn(64)
    assert (
        model.rollout_buffer.log_probs.shape[-1]
        == {"joint": 1, "per_agent": 2, "per_dim": n_action_dims(env.action_space)}[ratio]
    )


def test_use_sde_trains_with_per_dim_ratio():
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2))
    model = MultiCriticPPO("MlpPolicy", env, critic="multi", use_sde=True, n_steps=32, batch_size=32, n_epochs=1)
    model.learn(64)
    assert np.isfinite(model.logger.name_to_value["train/loss"])


class DictObs(gym.ObservationWrapper):
    """The toy env's observation split into a Dict of positions and goal vectors."""

    def __init__(self, env):
        super().__init__(env)
        n = env.unwrapped.n_agents
        self.observation_space = spaces.Dict(
            position=spaces.Box(-1, 1, (2 * n,), dtype=np.float32), to_goal=spaces.Box(-2, 2, (2 * n,), dtype=np.float32)
        )

    def observation(self, obs):
        per_agent = obs.reshape(-1, 4)
        return {"position": per_agent[:, :2].reshape(-1), "to_goal": per_agent[:, 2:].reshape(-1)}


@pytest.mark.parametrize("critic", ["hybrid", "multi"])
def test_dict_observations(critic):
    from sb3_multicritic import MultiCriticDictRolloutBuffer

    env = make_vec_env(lambda: DictObs(MultiAgentGoalEnv(n_agents=2)), n_envs=2)
    model = MultiCriticPPO("MultiInputPolicy", env, critic=critic, n_steps=32, batch_size=32, n_epochs=1)
    assert isinstance(model.rollout_buffer, MultiCriticDictRolloutBuffer)
    model.learn(64)
    assert model.predict(env.reset())[0].shape == (2, 4)


def test_cnn_policy():
    class ImageObs(gym.ObservationWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.observation_space = spaces.Box(0, 255, (36, 36, 1), dtype=np.uint8)

        def observation(self, obs):
            image = np.zeros((36, 36, 1), dtype=np.uint8)
            cells = np.clip(((obs.reshape(-1, 4)[:, :2] + 1) * 17).astype(int), 0, 35)
            image[cells[:, 0], cells[:, 1]] = 255
            return image

    env = make_vec_env(lambda: ImageObs(MultiAgentGoalEnv(n_agents=2)), n_envs=1)
    model = MultiCriticPPO("CnnPolicy", env, critic="multi", n_steps=16, batch_size=16, n_epochs=1)
    model.learn(16)
    assert model.policy.predict_values(model.policy.obs_to_tensor(env.reset())[0]).shape == (1, 2)


@pytest.fixture
def native_bfloat16_cpu(monkeypatch):
    """The bfloat16 path whatever this CPU is (emulated where it has no AMX or AVX-512 BF16: slower, same values)."""
    monkeypatch.setattr(policies, "native_bfloat16", lambda device_type: True)


@pytest.mark.parametrize(
    ("critic", "policy_kwargs"),
    [
        ("single", dict()),
        ("hybrid", dict(shared_actor=True)),
        ("multi", dict(shared_actor=True)),
        ("multi", dict(critic_net_arch=[[16], [8, 8]])),
    ],
)
@pytest.mark.usefixtures("native_bfloat16_cpu")
def test_mixed_precision_runs_the_hidden_layers_in_bfloat16_and_the_heads_in_float32(critic, policy_kwargs):
    """Every hidden layer's product (the input of each activation) is bfloat16, the action mean and the values
    are float32 and within bfloat16's rounding of the float32 policy with the same weights; parameters and
    gradients stay float32."""
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2))
    kwargs = dict(policy_kwargs, net_arch=dict(pi=[32, 32], vf=[32, 32]))
    exact = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=0, policy_kwargs=kwargs)
    mixed = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=0, policy_kwargs=dict(kwargs, mixed_precision=True))
    mixed.policy.load_state_dict(exact.policy.state_dict())
    activation_inputs = []
    for module in mixed.policy.modules():
        if isinstance(module, nn.Tanh):
            module.register_forward_hook(lambda module, inputs, output: activation_inputs.append(inputs[0].dtype))
    obs = th.randn(64, 8)
    distribution, values = mixed.policy.evaluate_distribution(obs)
    expected_distribution, expected_values = exact.policy.evaluate_distribution(obs)
    assert len(activation_inputs) >= 4 and set(activation_inputs) == {th.bfloat16}, activation_inputs
    mean = distribution.distribution.mean
    assert mean.dtype == th.float32 and values.dtype == th.float32
    th.testing.assert_close(mean, expected_distribution.distribution.mean, atol=2e-2, rtol=2e-2)
    th.testing.assert_close(values, expected_values, atol=2e-2, rtol=2e-2)
    assert not th.equal(values, expected_values)  # bfloat16 did round
    values.sum().backward()
    assert all(p.dtype == th.float32 and (p.grad is None or p.grad.dtype == th.float32) for p in mixed.policy.parameters())


@pytest.mark.parametrize(("critic", "shared_actor"), [("single", False), ("hybrid", True), ("multi", True)])
def test_mixed_precision_without_native_bfloat16_runs_float32_and_warns(monkeypatch, critic, shared_actor):
    """On a device without native bfloat16 products a mixed-precision policy computes what the float32 policy
    with the same weights computes, bit for bit, keeps its setting, and warns."""
    monkeypatch.setattr(policies, "native_bfloat16", lambda device_type: False)
    policies._warn_float32_fallback.cache_clear()
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2))
    kwargs = dict(shared_actor=shared_actor, net_arch=dict(pi=[32, 32], vf=[32, 32]))
    exact = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=0, policy_kwargs=kwargs).policy
    mixed = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=0, policy_kwargs=dict(kwargs, mixed_precision=True)).policy
    mixed.load_state_dict(exact.state_dict())
    obs = th.randn(64, 8)
    with pytest.warns(UserWarning, match="no native bfloat16 matrix products .* hidden layers run in float32"):
        distribution, values = mixed.evaluate_distribution(obs)
    expected_distribution, expected_values = exact.evaluate_distribution(obs)
    assert th.equal(values, expected_values)
    assert th.equal(distribution.distribution.mean, expected_distribution.distribution.mean)
    assert mixed.mixed_precision and mixed._get_constructor_parameters()["mixed_precision"]
    policies._warn_float32_fallback.cache_clear()


def test_native_bfloat16_reads_torch_cpu_probes(monkeypatch):
    """A CPU computes bfloat16 natively with AMX or AVX-512 BF16; without them, or where torch has renamed its
    probes, it does not; a device type with no bfloat16 support known here does not either."""
    probe = native_bfloat16.__wrapped__  # uncached
    for amx, avx512 in [(True, False), (False, True), (False, False)]:
        monkeypatch.setattr(th.cpu, "_is_amx_tile_supported", lambda amx=amx: amx, raising=False)
        monkeypatch.setattr(th.cpu, "_is_avx512_bf16_supported", lambda avx512=avx512: avx512, raising=False)
        assert probe("cpu") is (amx or avx512)
    monkeypatch.delattr(th.cpu, "_is_amx_tile_supported")
    monkeypatch.delattr(th.cpu, "_is_avx512_bf16_supported")
    assert probe("cpu") is False
    assert probe("mps") is False


@pytest.mark.usefixtures("native_bfloat16_cpu")
def test_mixed_precision_trains_saves_and_loads(tmp_path):
    """learn() with the bfloat16 hidden layers: the first epoch's ratio is 1 (the rollout and the update compute
    the same log-probabilities), and the setting survives save/load."""
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2))
    model = MultiCriticPPO(
        "MlpPolicy", env, n_steps=64, batch_size=128, n_epochs=1, learning_rate=0.0, seed=0,
        policy_kwargs=dict(shared_actor=True, mixed_precision=True),
    )  # fmt: skip
    model.learn(128)
    assert model.logger.name_to_value["train/clip_fraction"] == 0.0
    assert model.logger.name_to_value["train/approx_kl"] == 0.0  # float32 rollout log-probs would give about 1e-8
    model.save(tmp_path / "model.zip")
    loaded = MultiCriticPPO.load(tmp_path / "model.zip")
    assert loaded.policy.mixed_precision
    obs = np.random.default_rng(0).uniform(-1, 1, (4, 8)).astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_bfloat16_tanh_equals_torch_tanh_bit_for_bit():
    """Values and gradients of :class:`Bfloat16Tanh` equal ``torch.tanh``'s exactly, on a strided input of several
    pieces; float32 goes through ``torch.tanh``."""
    th.manual_seed(0)
    inputs = (3 * th.randn(3, 50_000, 2)).bfloat16().transpose(0, 2).requires_grad_()  # not contiguous
    grad = th.randn(inputs.shape).bfloat16()
    output = Bfloat16Tanh()(inputs)
    output.backward(grad)
    expected_inputs = inputs.detach().clone().requires_grad_()
    expected = th.tanh(expected_inputs)
    expected.backward(grad)
    assert output.dtype == th.bfloat16 and output.shape == expected.shape
    assert th.equal(output, expected) and th.equal(inputs.grad, expected_inputs.grad)
    with th.no_grad():  # the rollout's path, without the autograd function
        assert th.equal(Bfloat16Tanh()(inputs), expected)
    single = th.randn(5, 3)
    assert th.equal(Bfloat16Tanh()(single), th.tanh(single))


def test_ensemble_first_layer_reads_as_one_matrix_through_training_and_loading():
    """The first layer's (k, in, out) weights are stored input-major: (in, k * out) is a view, also after an
    optimizer step and a load_state_dict of contiguous weights; the state dict keeps the (k, in, out) shape."""
    ensemble = EnsembleCritic(5, 7, [16, 8], nn.Tanh)
    optimizer = th.optim.Adam(ensemble.parameters())
    ensemble(th.randn(3, 7)).sum().backward()
    optimizer.step()
    state = {key: value.contiguous() for key, value in ensemble.state_dict().items()}
    assert state["weights.0"].shape == (5, 7, 16)
    loaded = EnsembleCritic(5, 7, [16, 8], nn.Tanh)
    loaded.load_state_dict(state)
    for module in (ensemble, loaded):
        first = module.weights[0]
        assert first.transpose(0, 1).reshape(7, 5 * 16).data_ptr() == first.data_ptr()
        assert first.transpose(0, 1).is_contiguous()
    features = th.randn(4, 7)
    assert th.equal(loaded(features), ensemble(features))


@pytest.mark.parametrize("critic", ["single", "hybrid", "multi"])
@pytest.mark.usefixtures("native_bfloat16_cpu")
def test_mixed_precision_tanh_layers_compute_what_torch_tanh_computes(critic):
    """A mixed-precision policy's hidden tanh layers are :class:`Bfloat16Tanh` (``activation_fn`` saved as
    ``nn.Tanh``); with each put back to ``nn.Tanh``, values, action means and every gradient are the same bits."""
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2))
    policy_kwargs = dict(shared_actor=critic != "single", mixed_precision=True, net_arch=dict(pi=[32, 32], vf=[32, 32]))
    fast = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=0, policy_kwargs=policy_kwargs).policy
    plain = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=0, policy_kwargs=policy_kwargs).policy
    plain.load_state_dict(fast.state_dict())
    replaced = 0
    for module in list(plain.modules()):
        for name, child in module.named_children():
            if isinstance(child, Bfloat16Tanh):
                setattr(module, name, nn.Tanh())
                replaced += 1
    assert replaced >= 3 and not any(isinstance(m, Bfloat16Tanh) for m in plain.modules())
    assert fast._get_constructor_parameters()["activation_fn"] is nn.Tanh
    obs = th.randn(64, 8)
    outputs = []
    for policy in (fast, plain):
        distribution, values = policy.evaluate_distribution(obs)
        mean = distribution.distribution.mean
        (values.sum() + distribution.log_prob(mean.detach() + 0.1).sum()).backward()
        outputs.append([mean, values] + [p.grad for p in policy.parameters()])
    assert all(th.equal(a, b) for a, b in zip(*outputs, strict=True))
