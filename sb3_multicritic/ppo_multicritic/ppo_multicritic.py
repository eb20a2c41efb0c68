"""Multi-critic Proximal Policy Optimization (Alon & Zhou, "Multi-Agent Reinforcement Learning for UAV
Coordination by Multi-Critic Policy Gradient Optimization")."""

from collections import deque
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import explained_variance, obs_as_tensor
from stable_baselines3.common.vec_env import (
    VecEnv,
    VecNormalize,
    unwrap_vec_wrapper,
)
from torch.nn import functional as F

from sb3_multicritic.common.buffers import (
    MultiCriticDictRolloutBuffer,
    MultiCriticRolloutBuffer,
)
from sb3_multicritic.common.distributions import log_prob_per_dim, n_action_dims
from sb3_multicritic.common.metrics import similarity
from sb3_multicritic.common.policies import MultiCriticPolicy
from sb3_multicritic.common.type_aliases import (
    CRITIC_MODES,
    RATIO_MODES,
    CriticMode,
    RatioMode,
    StepArraysSource,
    n_value_outputs,
)
from sb3_multicritic.common.wrappers import (
    alive_from_info,
    alive_from_infos,
    find_reward_vector,
    reward_vectors_from_infos,
)
from sb3_multicritic.ppo_multicritic.policies import (
    CnnPolicy,
    MlpPolicy,
    MultiInputPolicy,
)

SelfMultiCriticPPO = TypeVar("SelfMultiCriticPPO", bound="MultiCriticPPO")


def _masked_mean(values: th.Tensor, mask: th.Tensor | None) -> th.Tensor:
    """Mean of ``values`` over the entries where ``mask`` is 1 (plain mean when ``mask`` is None)."""
    if mask is None:
        return values.mean()
    return (values * mask).sum() / mask.sum().clamp(min=1.0)


def _normalize_columns(values: th.Tensor, mask: th.Tensor | None) -> th.Tensor:
    """Standardize each column over the rows where ``mask`` is 1 (unbiased std, like ``Tensor.std``)."""
    if mask is None:
        return (values - values.mean(dim=0)) / (values.std(dim=0) + 1e-8)
    count = mask.sum(dim=0)
    mean = (values * mask).sum(dim=0) / count.clamp(min=1.0)
    var = (((values - mean) ** 2) * mask).sum(dim=0) / (count - 1.0).clamp(min=1.0)
    return (values - mean) / (var.sqrt() + 1e-8) * mask


def _is_moment(value: Any, parameter: th.Tensor) -> bool:
    """Whether an optimizer state entry is a per-element tensor of ``parameter`` (Adam's moments, not its step)."""
    return isinstance(value, th.Tensor) and value.shape == parameter.shape


def _env_attribute(env: VecEnv, name: str) -> Any:
    """An attribute of the first env (through its wrappers), None when it has none. ``has_attr`` first: a
    ``get_attr`` of a missing attribute kills a ``SubprocVecEnv`` worker."""
    return env.get_attr(name, indices=[0])[0] if env.has_attr(name) else None


def _reset_infos(venv: VecEnv) -> list[dict[str, Any]]:
    """The infos of the envs' last resets: ``VecEnv.reset_infos``, empty for a VecEnv that keeps none."""
    infos = getattr(venv, "reset_infos", None)
    return list(infos) if infos is not None and len(infos) == venv.num_envs else [{} for _ in range(venv.num_envs)]


def _evaluate_distribution(policy: BasePolicy, obs: th.Tensor) -> tuple[Distribution, th.Tensor]:
    """The action distribution and the values of ``obs``: one pass for a MultiCriticPolicy, SB3's public methods
    (features twice) for another ActorCriticPolicy."""
    if isinstance(policy, MultiCriticPolicy):
        return policy.evaluate_distribution(obs)
    return policy.get_distribution(obs), policy.predict_values(obs)  # type: ignore[attr-defined]


class MultiCriticPPO(PPO):
    """
    Proximal Policy Optimization with one critic per reward component (multi-critic policy optimization).

    One actor outputs the joint action of all agents (``action_groups`` splits it per agent). The env reports
    one reward per agent in ``info[reward_key]``; each component i gets its own value estimate V^i, its own
    GAE advantage A^i, and its advantage multiplies the PPO ratio of its own slice of the action.

    :param policy: the policy model (``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"`` or a class)
    :param env: the environment (an id, a Gymnasium env or a VecEnv)
    :param critic: ``"single"`` (one critic on the summed reward: exactly SB3's PPO), ``"hybrid"`` (one critic
        with one value output per component), ``"multi"`` (one critic network per component, each on the joint
        observation) or ``"shared"`` (one critic network applied to each agent's slot of the observation: a value
        per agent from parameters that do not grow with the number of agents; needs an observation of equal slots)
    :param ratio: granularity of the probability ratio: ``"joint"`` (SB3's, advantage summed over components),
        ``"per_agent"`` (product over each agent's dimensions) or ``"per_dim"`` (one ratio per action dimension,
        the paper's surrogate). Default: ``"joint"`` for single, ``"per_dim"`` otherwise; a single critic with
        ``"per_agent"`` or ``"per_dim"`` puts its one advantage in every unit.
    :param action_groups: number of action dimensions of each component, in order; by default the env's
        ``action_groups`` attribute when it has one, else an equal split
    :param n_critics: number of reward components; inferred from the env's ``reward_space`` or from the
        first step's info when None
    :param reward_key: info key of the reward vector (MO-Gymnasium's ``"vector_reward"`` is the fallback)
    :param bound_coef: weight of the bound loss, the squared distance by which the Gaussian policy's mean leaves
        the Box action bounds (rl_games' ``bounds_loss_coef``; 0, the default, turns it off). Actions are clipped
        to the bounds, so a mean far outside them explores nothing on that dimension; the loss keeps it near.
    :param normalize_value: value normalization (MAPPO's ValueNorm, rl_games' ``normalize_value``): a running mean
        and variance of the returns per value output (:class:`~sb3_multicritic.common.value_norm.ValueNormalizer`,
        updated with each rollout's returns before the update, alive steps only), the value networks predicting
        normalized values and the value loss taken in normalized units (value clipping too); GAE, the rollout
        buffer's values and returns and the logs stay in the reward's units. The statistics are saved with the
        model. Needs a :class:`~sb3_multicritic.common.policies.MultiCriticPolicy`; every critic mode. False
        (default): no normalization, and ``critic="single"`` is SB3's PPO bit for bit.
    :param freeze_absent_critics: leave the value parameters of an agent that is absent from a whole minibatch
        untouched by that minibatch's optimizer step, optimizer state included (the paper's multi-critic: an absent
        drone's critic is not updated). Adam moves a parameter whose gradient is zero while its moments decay; this
        restores the agent's parameters and moment slices after the step (:meth:`MultiCriticPolicy.agent_value_parameters`:
        a multi critic's member, a hybrid head's row; the step count of a stacked ensemble's tensors is shared by its
        members). The hybrid trunk and the shared critic serve every agent and are trained as usual. False (default):
        the optimizer steps every parameter.
    :param kwargs: every other argument of :class:`stable_baselines3.PPO`, with the same meaning.
        ``normalize_advantage`` normalizes each component's advantage over the minibatch, and ``vf_coef``
        weighs the sum of the per-critic value losses.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: MultiCriticPolicy
    rollout_buffer: MultiCriticRolloutBuffer

    def __init__(
        self,
        policy: str | type[MultiCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        critic: CriticMode = "multi",
        ratio: RatioMode | None = None,
        action_groups: list[int] | None = None,
        n_critics: int | None = None,
        reward_key: str = "reward_vector",
        bound_coef: float = 0.0,
        normalize_value: bool = False,
        freeze_absent_critics: bool = False,
        _init_setup_model: bool = True,
    ):
        if critic not in CRITIC_MODES:
            raise ValueError(f"Unknown critic {critic!r}: expected one of {CRITIC_MODES}")
        if ratio is not None and ratio not in RATIO_MODES:
            raise ValueError(f"Unknown ratio {ratio!r}: expected one of {RATIO_MODES} (or None for the default)")
        if n_critics is not None and (not isinstance(n_critics, (int, np.integer)) or n_critics < 1):
            raise ValueError(f"n_critics must be a positive integer or None, got {n_critics!r}")
        self.critic: CriticMode = critic
        self.ratio = ratio if ratio is not None else ("joint" if critic == "single" else "per_dim")
        self.action_groups = None if action_groups is None else [int(size) for size in action_groups]
        self.n_critics: int = 0 if n_critics is None else int(n_critics)  # 0 until inferred from the env
        self.reward_key = reward_key
        if not np.isfinite(bound_coef) or bound_coef < 0:
            raise ValueError(f"bound_coef must be a finite number >= 0, got {bound_coef!r}")
        self.bound_coef = float(bound_coef)
        self.normalize_value = bool(normalize_value)
        self.freeze_absent_critics = bool(freeze_absent_critics)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=n_epochs,
            gamma=gamma,
            gae_lambda=gae_lambda,
            clip_range=clip_range,
            clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            target_kl=target_kl,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup

    def _setup_model(self) -> None:
        if self.env is not None:
            self._check_env_reward_scaling(self.env)
            if not self.n_critics:
                self.n_critics = self._infer_n_critics(self.env)
            if self.action_groups is None:
                self.action_groups = self._env_action_groups(self.env)
        if not self.n_critics:
            raise ValueError("n_critics is unknown: pass n_critics or an env")
        self._setup_action_groups()
        if self.bound_coef > 0 and (self.use_sde or not isinstance(self.action_space, spaces.Box)):
            raise ValueError(
                f"bound_coef={self.bound_coef} needs a diagonal Gaussian policy (a Box action space and use_sde=False), "
                f"got {self.action_space} with use_sde={self.use_sde}"
            )

        if self.policy_kwargs.get("normalize_value", self.normalize_value) != self.normalize_value:
            raise ValueError(
                f"policy_kwargs normalize_value={self.policy_kwargs['normalize_value']!r} and the algorithm's "
                f"normalize_value={self.normalize_value!r} disagree: pass normalize_value to MultiCriticPPO only"
            )
        if issubclass(self.policy_class, MultiCriticPolicy):
            self.policy_kwargs = {**self.policy_kwargs, "critic": self.critic, "n_critics": self.n_critics}
            if self.normalize_value:  # only then: the policy kwargs of a run without it stay SB3's
                self.policy_kwargs["normalize_value"] = True
        elif self.normalize_value:
            raise TypeError(
                f"normalize_value=True needs a MultiCriticPolicy (MlpPolicy, CnnPolicy, MultiInputPolicy or a subclass), "
                f"got {self.policy_class.__name__}"
            )
        elif self.critic != "single":
            raise TypeError(
                f"critic={self.critic!r} needs a policy with one value output per reward component, a MultiCriticPolicy "
                f"(MlpPolicy, CnnPolicy, MultiInputPolicy or a subclass); {self.policy_class.__name__} has one value "
                "output: subclass MultiCriticPolicy, or use critic='single'"
            )
        if self.rollout_buffer_class is None:
            dict_obs = isinstance(self.observation_space, spaces.Dict)
            self.rollout_buffer_class = MultiCriticDictRolloutBuffer if dict_obs else MultiCriticRolloutBuffer
        if not issubclass(self.rollout_buffer_class, MultiCriticRolloutBuffer):
            raise TypeError(
                f"rollout_buffer_class must be a MultiCriticRolloutBuffer subclass, got {self.rollout_buffer_class.__name__}"
            )
        n_log_probs = {"joint": 1, "per_agent": self.n_critics, "per_dim": self._n_dims}[self.ratio]
        ours = ("n_values", "n_critics", "n_log_probs", "n_agents")  # n_agents: the name in zips of earlier releases
        self.rollout_buffer_kwargs = {
            **{key: value for key, value in self.rollout_buffer_kwargs.items() if key not in ours},
            "n_values": self.n_value_outputs,
            "n_critics": self.n_critics,
            "n_log_probs": n_log_probs,
        }
        super()._setup_model()
        self.ep_vector_buffer: deque = deque(maxlen=self._stats_window_size)
        self._last_alive: np.ndarray | None = None
        self._episode_vector_returns: np.ndarray | None = None

    @property
    def n_value_outputs(self) -> int:
        """Number of value estimates per state: 1 for ``"single"``, ``n_critics`` otherwise."""
        return n_value_outputs(self.critic, self.n_critics)

    def _check_env_reward_scaling(self, env: VecEnv) -> None:
        vec_normalize = unwrap_vec_wrapper(env, VecNormalize)
        if self.critic != "single" and vec_normalize is not None and vec_normalize.norm_reward:
            raise ValueError(
                f"VecNormalize(norm_reward=True) scales only the scalar reward, not the reward vector in info, so it "
                f"cannot be used with critic={self.critic!r}. Use VecNormalize(norm_reward=False) (observation "
                "normalization is supported) or critic='single'."
            )

    def _infer_n_critics(self, env: VecEnv) -> int:
        """
        The number of reward components: the env's ``reward_space``; else, for ``critic="single"``, 1 (pass
        ``n_critics`` to log the components of a vector reported in info without a ``reward_space``), and for
        hybrid and multi the length of the first step's reward vector.
        """
        reward_space = _env_attribute(env, "reward_space")
        if reward_space is not None:
            return int(np.prod(reward_space.shape))
        if self.critic == "single":
            return 1
        # Probe one step. The seeds of env and action space are (re)applied afterwards by set_random_seed,
        # and learn() starts with a reset, so the probe leaves no trace in a seeded run.
        env.reset()
        actions = np.stack([self.action_space.sample() for _ in range(env.num_envs)])
        infos = env.step(actions)[3]
        vector = find_reward_vector(infos[0], self.reward_key) if len(infos) else None
        if vector is None:
            raise ValueError(
                f"critic={self.critic!r} needs a reward vector: the env declares no reward_space and its first step's "
                f"info has neither {self.reward_key!r} nor 'vector_reward' "
                f"(info keys: {sorted(infos[0]) if len(infos) else 'no infos'})."
            )
        return int(vector.size)

    @staticmethod
    def _env_action_groups(env: VecEnv) -> list[int] | None:
        """The env's own ``action_groups`` attribute (joint envs, ArmEnv), if it declares one."""
        groups = _env_attribute(env, "action_groups")
        return None if groups is None else [int(size) for size in groups]

    def _setup_action_groups(self) -> None:
        k = self.n_critics
        n_dims = n_action_dims(self.action_space)
        if isinstance(self.action_space, spaces.Discrete) and k > 1 and self.ratio != "joint":
            raise ValueError(
                f"A Discrete action space has one dimension and cannot be split among {k} components with "
                f"ratio={self.ratio!r}: use MultiDiscrete actions (one sub-action per agent) or ratio='joint'"
            )
        if self.action_groups is None and n_dims % k == 0:
            self.action_groups = [n_dims // k] * k
        self._n_dims = n_dims
        self._dim_group: np.ndarray | None = None
        if self.action_groups is None:
            if self.ratio != "joint" and n_dims < k:
                raise ValueError(
                    f"The action has {n_dims} dimension(s) for {k} components, so the components share it (e.g. the "
                    f"objectives of one agent, as in MO-Gymnasium): that needs ratio='joint' (got ratio={self.ratio!r}); "
                    "action_groups cannot give each component its own part"
                )
            if self.ratio != "joint":
                raise ValueError(
                    f"The action has {n_dims} dimensions, which cannot be split equally among {k} components: "
                    f"pass action_groups (the dimensions of each component, summing to {n_dims}), or ratio='joint' when "
                    "the components share the action (objectives of one agent rather than agents)"
                )
            return  # joint ratio over an action that is not split per component
        groups = self.action_groups
        if len(groups) != k or any(size < 1 for size in groups) or sum(groups) != n_dims:
            raise ValueError(
                f"action_groups={groups} must give {k} positive sizes (one per component) that sum to the "
                f"{n_dims} action dimensions of {self.action_space}"
            )
        self._dim_group = np.repeat(np.arange(k), groups)
        self._dim_group_th = th.as_tensor(self._dim_group, dtype=th.long)

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset=force_reset)
        self._check_env_reward_scaling(self.env)  # type: ignore[arg-type]
        self._last_alive = None

    def _maybe_recommend_cpu(self, mlp_class_name: str = "MultiCriticPolicy") -> None:
        """SB3's hint to train an MLP policy on the CPU, for this algorithm's MlpPolicy (and SB3's)."""
        name = "ActorCriticPolicy" if self.policy_class.__name__ == "ActorCriticPolicy" else mlp_class_name
        super()._maybe_recommend_cpu(name)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_last_alive", "_episode_vector_returns", "_dim_group_th"]

    # ------------------------------------------------------------------ helpers of the loss

    def _dim_mask(self, alive: th.Tensor | None) -> th.Tensor | None:
        """(batch, n_dims) mask of the action dimensions whose agent is alive."""
        if alive is None or self._dim_group is None:
            return None
        return alive[:, self._dim_group_th.to(alive.device)]

    def _log_prob_units(self, distribution: Distribution, actions: th.Tensor, alive: th.Tensor | None) -> th.Tensor:
        """Log-probabilities at the granularity of ``ratio``: (batch, 1), (batch, n_critics) or (batch, n_dims)."""
        if self.ratio == "joint" and alive is None:
            return distribution.log_prob(actions).reshape(-1, 1)
        per_dim = log_prob_per_dim(distribution, actions)
        dim_mask = self._dim_mask(alive)
        if dim_mask is not None:
            per_dim = per_dim * dim_mask
        if self.ratio == "per_dim":
            return per_dim
        if self.ratio == "joint":
            return per_dim.sum(dim=1, keepdim=True)
        per_agent = th.zeros(per_dim.shape[0], self.n_critics, device=per_dim.device)
        return per_agent.index_add_(1, self._dim_group_th.to(per_dim.device), per_dim)

    def _policy_advantages(self, advantages: th.Tensor, alive: th.Tensor | None) -> tuple[th.Tensor, th.Tensor | None]:
        """
        Advantages matched to the ratios (the paper's stacking over each agent's dimensions), and their mask.

        :param advantages: (batch, n_value_outputs)
        :param alive: (batch, n_critics) or None when every agent is alive
        :return: advantages of shape (batch, n_log_probs) and the mask of the same shape (None: no masking)
        """
        if self.ratio == "joint":
            if alive is not None and advantages.shape[1] == alive.shape[1]:
                advantages = advantages * alive
            joint = advantages.sum(dim=1)
            if self.normalize_advantage and len(joint) > 1:
                joint = (joint - joint.mean()) / (joint.std() + 1e-8)
            return joint.unsqueeze(1), None
        if advantages.shape[1] == 1 < self.n_critics:  # one value of the summed reward: its advantage in every unit
            if self.normalize_advantage and len(advantages) > 1:
                advantages = _normalize_columns(advantages, None)
            if self.ratio == "per_agent":
                return advantages.expand(-1, self.n_critics), alive
            return advantages.expand(-1, self._n_dims), self._dim_mask(alive)
        if self.normalize_advantage and len(advantages) > 1:
            advantages = _normalize_columns(advantages, alive)
        if self.ratio == "per_agent":
            return advantages, alive
        dim_index = self._dim_group_th.to(advantages.device)
        return advantages[:, dim_index], self._dim_mask(alive)

    # ------------------------------------------------------------------ rollouts

    def _reset_episode_state(self) -> None:
        """Alive masks and vector returns of the episodes that the env's last reset started."""
        venv = self.env.unwrapped
        k = self.n_critics
        self._last_alive = alive_from_infos([info or {} for info in _reset_infos(venv)], k)
        self._episode_vector_returns = np.zeros((self.n_envs, k), dtype=np.float64)

    def _setup_learn(
        self, total_timesteps: int, callback: Any = None, reset_num_timesteps: bool = True, *args: Any, **kwargs: Any
    ):
        resets = reset_num_timesteps or self._last_obs is None
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, *args, **kwargs)
        if resets or self._last_alive is None:
            self._reset_episode_state()
        return result

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """
        Collect ``n_rollout_steps`` per env into the rollout buffer, with per-component rewards, dones and masks.

        Same as SB3's ``OnPolicyAlgorithm.collect_rollouts``, plus: the reward vector is read from the infos
        (hybrid/multi train on it, single on the scalar reward), an agent whose ``info["alive"]`` turns False
        ends its own component, and time-limit truncations bootstrap every component's value.
        """
        assert self._last_obs is not None, "No previous observation was provided"
        assert isinstance(rollout_buffer, MultiCriticRolloutBuffer)
        assert self._last_alive is not None and self._episode_vector_returns is not None
        self.policy.set_training_mode(False)
        k = self.n_critics
        n_steps = 0
        rollout_buffer.reset()
        if self.use_sde:
            self.policy.reset_noise(env.num_envs)

        callback.on_rollout_start()

        while n_steps < n_rollout_steps:
            if self.use_sde and self.sde_sample_freq > 0 and n_steps % self.sde_sample_freq == 0:
                self.policy.reset_noise(env.num_envs)

            with th.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)  # type: ignore[arg-type]
                if isinstance(self.policy, MultiCriticPolicy):
                    distribution, values = self.policy.evaluate_distribution(obs_tensor)
                    actions = distribution.get_actions()
                    alive_tensor = (
                        None
                        if self._last_alive.all()
                        else th.as_tensor(self._last_alive, dtype=th.float32, device=self.device)
                    )
                    log_probs = self._log_prob_units(distribution, actions, alive_tensor)
                else:  # a plain ActorCriticPolicy (critic="single"): its forward(), as SB3's PPO calls it
                    actions, values, log_probs = self.policy(obs_tensor)
                    log_probs = log_probs.reshape(-1, 1)
            actions = actions.cpu().numpy().reshape((-1, *self.action_space.shape))  # type: ignore[misc]

            clipped_actions = actions
            if isinstance(self.action_space, spaces.Box):
                if self.policy.squash_output:
                    clipped_actions = self.policy.unscale_action(clipped_actions)
                else:
                    clipped_actions = np.clip(actions, self.action_space.low, self.action_space.high)

            new_obs, rewards, dones, infos = env.step(clipped_actions)

            self.num_timesteps += env.num_envs

            callback.update_locals(locals())
            if not callback.on_step():
                return False

            self._update_info_buffer(infos, dones)
            n_steps += 1
            if len(infos) != env.num_envs:  # a VecEnv may return no infos: nothing to read from them
                infos = [{} for _ in range(env.num_envs)]

            if isinstance(self.action_space, spaces.Discrete):
                actions = actions.reshape(-1, 1)

            arrays = self._step_arrays(env, infos, k)
            if self.critic == "single":
                step_rewards = np.array(rewards).reshape(-1, 1)
                vectors = (
                    arrays[self.reward_key] if arrays and self.reward_key in arrays else self._optional_reward_vectors(infos)
                )
            else:
                vectors = (
                    arrays[self.reward_key]
                    if arrays and self.reward_key in arrays
                    else reward_vectors_from_infos(infos, self.reward_key, k)
                )
                step_rewards = vectors.copy()
            info_alive = arrays["alive"] if arrays and "alive" in arrays else alive_from_infos(infos, k)
            agent_ended = self._last_alive & ~info_alive
            if self.critic == "single":
                component_dones = dones.reshape(-1, 1)
            else:
                component_dones = dones.reshape(-1, 1) | agent_ended

            for idx, done in enumerate(dones):
                if (
                    done
                    and infos[idx].get("terminal_observation") is not None
                    and infos[idx].get("TimeLimit.truncated", False)
                ):
                    terminal_obs = self.policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                    with th.no_grad():
                        terminal_value = self.policy.predict_values(terminal_obs)[0]  # type: ignore[arg-type]
                    step_rewards[idx] += self.gamma * terminal_value.cpu().numpy()

            rollout_buffer.add(
                self._last_obs,  # type: ignore[arg-type]
                actions,
                step_rewards,
                self._last_episode_starts,  # type: ignore[arg-type]
                values,
                log_probs,
                component_dones,
                self._last_alive,
            )
            self._track_episodes(vectors, dones)
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones
            self._last_alive = self._next_alive(info_alive, dones, env)

        with th.no_grad():
            values = self.policy.predict_values(obs_as_tensor(new_obs, self.device))  # type: ignore[arg-type]

        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)

        callback.update_locals(locals())

        callback.on_rollout_end()

        return True

    def _step_arrays(self, env: VecEnv, infos: list[dict[str, Any]], k: int) -> dict[str, np.ndarray] | None:
        """
        The step's reward vectors and alive masks in one piece, when the VecEnv under ``env`` keeps them
        (:attr:`GymnasiumVecEnv.step_arrays <sb3_multicritic.common.vec_env.GymnasiumVecEnv.step_arrays>`) and no
        wrapper replaced the infos; only arrays of the expected shape (n_envs, k) with finite values are taken
        (the per-env path explains anything else). None: read the infos.
        """
        venv = env.unwrapped
        if not isinstance(venv, StepArraysSource) or venv.step_infos is not infos:
            return None
        arrays = {}
        vectors = venv.step_arrays.get(self.reward_key)
        if vectors is not None and vectors.shape == (env.num_envs, k) and np.isfinite(vectors).all():
            arrays[self.reward_key] = vectors.astype(np.float32, copy=False)
        alive = venv.step_arrays.get("alive")
        if alive is not None and alive.shape == (env.num_envs, k):
            arrays["alive"] = alive.astype(bool, copy=False)
        return arrays

    def _optional_reward_vectors(self, infos: list[dict[str, Any]]) -> np.ndarray | None:
        """Reward vectors for logging under ``critic="single"``: None when the env reports none."""
        if find_reward_vector(infos[0], self.reward_key) is None:
            return None
        return reward_vectors_from_infos(infos, self.reward_key, self.n_critics)

    def _next_alive(self, info_alive: np.ndarray, dones: np.ndarray, env: VecEnv) -> np.ndarray:
        """The alive mask of the next observation: the reset info's for envs that just reset."""
        if not dones.any():
            return info_alive
        venv = env.unwrapped
        next_alive = info_alive.copy()
        reset_alive = venv.reset_arrays.get("alive") if isinstance(venv, StepArraysSource) else None
        if reset_alive is not None and reset_alive.shape == info_alive.shape:
            next_alive[dones] = reset_alive[dones]
            return next_alive
        reset_infos = _reset_infos(venv)
        for idx in np.flatnonzero(dones):
            next_alive[idx] = alive_from_info(reset_infos[idx] or {}, info_alive.shape[1])
        return next_alive

    def _track_episodes(self, vectors: np.ndarray | None, dones: np.ndarray) -> None:
        """Accumulate per-component episode returns; store them when an episode ends."""
        if vectors is None:
            return
        returns = self._episode_vector_returns
        assert returns is not None
        returns += vectors
        for idx in np.flatnonzero(dones):
            self.ep_vector_buffer.append(returns[idx].copy())
            returns[idx] = 0.0

    def dump_logs(self, iteration: int = 0) -> None:
        """SB3's rollout logs plus ``rollout/ep_rew_<i>_mean``, ``rollout/aggregated_reward`` and ``rollout/similarity``."""
        if len(self.ep_vector_buffer) > 0:
            mean_vector = np.mean(np.stack(self.ep_vector_buffer), axis=0)
            for i, value in enumerate(mean_vector):
                self.logger.record(f"rollout/ep_rew_{i}_mean", float(value))
            self.logger.record("rollout/aggregated_reward", float(mean_vector.sum()))
            self.logger.record("rollout/similarity", similarity(mean_vector))
        super().dump_logs(iteration)

    # ------------------------------------------------------------------ training

    def _losses(
        self,
        rollout_data: Any,
        clip_range: float,
        clip_range_vf: float | None,
        use_masks: bool,
    ) -> tuple[th.Tensor, dict[str, Any]]:
        """
        The loss of one minibatch: clipped surrogate over the ratio units, per-critic value loss, entropy.

        :param rollout_data: a minibatch of the rollout buffer
        :param clip_range: the PPO clip range
        :param clip_range_vf: the value clip range (None: no value clipping)
        :param use_masks: whether to apply the alive masks (False when every agent is alive)
        :return: the total loss and its parts (tensors) for logging and early stopping
        """
        actions = rollout_data.actions
        if isinstance(self.action_space, spaces.Discrete):
            actions = rollout_data.actions.long().flatten()
        alive = rollout_data.alive if use_masks else None

        distribution, values = _evaluate_distribution(self.policy, rollout_data.observations)
        log_prob = self._log_prob_units(distribution, actions, alive)
        entropy = distribution.entropy()
        advantages, unit_mask = self._policy_advantages(rollout_data.advantages, alive)

        ratio = th.exp(log_prob - rollout_data.old_log_prob)
        policy_loss_1 = advantages * ratio
        policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
        policy_loss = -_masked_mean(th.min(policy_loss_1, policy_loss_2), unit_mask)

        normalizer = getattr(self.policy, "value_normalizer", None)
        scale = None if normalizer is None else normalizer.std  # the value loss in normalized units
        returns = rollout_data.returns
        if clip_range_vf is None:
            values_pred = values
        else:
            bound = clip_range_vf if scale is None else clip_range_vf * scale
            values_pred = rollout_data.old_values + th.clamp(values - rollout_data.old_values, -bound, bound)
        if scale is not None:
            values_pred, returns = values_pred / scale, returns / scale
        value_mask = alive if self.critic != "single" else None
        critic_losses = self._value_losses(returns, values_pred, value_mask)
        value_loss = critic_losses.sum()

        if entropy is None:
            entropy_loss = -th.mean(-log_prob.sum(dim=1))
        else:
            entropy_loss = -th.mean(entropy)

        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        bound_loss = None
        if self.bound_coef > 0:
            bound_loss = self._bound_loss(distribution)
            loss = loss + self.bound_coef * bound_loss
        with th.no_grad():
            log_ratio = (log_prob - rollout_data.old_log_prob).sum(dim=1)
            approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio)
            clip_fraction = _masked_mean((th.abs(ratio - 1) > clip_range).float(), unit_mask)
        parts = dict(
            policy_loss=policy_loss,
            value_loss=value_loss,
            critic_losses=critic_losses,
            entropy_loss=entropy_loss,
            approx_kl=approx_kl_div,
            clip_fraction=clip_fraction,
            bound_loss=bound_loss,
        )
        return loss, parts

    def _bound_loss(self, distribution: Distribution) -> th.Tensor:
        """Mean over the minibatch of the summed squared excess of the Gaussian mean over the action bounds."""
        mean = distribution.distribution.mean  # type: ignore[union-attr]
        low = th.as_tensor(self.action_space.low, dtype=mean.dtype, device=mean.device).reshape(1, -1)
        high = th.as_tensor(self.action_space.high, dtype=mean.dtype, device=mean.device).reshape(1, -1)
        excess = F.relu(mean - high) + F.relu(low - mean)
        return (excess**2).sum(dim=1).mean()

    def train(self) -> None:
        """Update policy and critics on the rollout buffer (multi-critic clipped surrogate, per-critic value loss)."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        clip_range_vf = None
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]

        entropy_losses, pg_losses, value_losses, clip_fractions, critic_losses, bound_losses = [], [], [], [], [], []
        use_masks = not self.rollout_buffer.all_alive
        self._update_value_normalizer(use_masks)
        absent_throughout = self._log_join_value_quality() if use_masks else None
        probe = self._absent_values_probe(absent_throughout) if absent_throughout is not None else None
        freeze = use_masks and self.freeze_absent_critics and bool(self.policy.agent_value_parameters())

        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                loss, parts = self._losses(rollout_data, clip_range, clip_range_vf, use_masks)
                pg_losses.append(parts["policy_loss"].item())
                clip_fractions.append(parts["clip_fraction"].item())
                value_losses.append(parts["value_loss"].item())
                critic_losses.append(parts["critic_losses"].detach().cpu().numpy())
                entropy_losses.append(parts["entropy_loss"].item())
                if parts["bound_loss"] is not None:
                    bound_losses.append(parts["bound_loss"].item())
                approx_kl_div = parts["approx_kl"].cpu().numpy()
                approx_kl_divs.append(approx_kl_div)

                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break

                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                absent = (rollout_data.alive.sum(dim=0) == 0) if freeze else None
                frozen = self._hold_absent_critics(absent) if absent is not None and absent.any() else None
                self.policy.optimizer.step()
                if frozen is not None:
                    self._release_absent_critics(frozen)

            self._n_updates += 1
            if not continue_training:
                break

        buffer_values, buffer_returns = self.rollout_buffer.values, self.rollout_buffer.returns
        if probe is not None:
            self._log_absent_value_drift(*probe)
        explained_var = explained_variance(buffer_values.flatten(), buffer_returns.flatten())

        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if bound_losses:
            self.logger.record("train/bound_loss", np.mean(bound_losses))
        if self.n_value_outputs > 1:
            mean_critic_losses = np.mean(np.stack(critic_losses), axis=0)
            for i in range(self.n_value_outputs):
                self.logger.record(f"train/value_loss_{i}", float(mean_critic_losses[i]))
                self.logger.record(
                    f"train/explained_variance_{i}", explained_variance(buffer_values[:, i], buffer_returns[:, i])
                )
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if self.clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    def _hold_absent_critics(self, absent: th.Tensor) -> list[tuple]:
        """
        Before an optimizer step: the value parameters and optimizer moments of the agents ``absent`` (n_critics,)
        bool, saved for :meth:`_release_absent_critics`; a parameter wholly an absent agent's loses its gradient,
        so that the optimizer skips it altogether.
        """
        rows = absent.nonzero().flatten()
        optimizer, held = self.policy.optimizer, []
        for parameter, agent in self.policy.agent_value_parameters():
            if agent is not None:
                if absent[agent]:
                    parameter.grad = None
                continue
            state = optimizer.state.get(parameter, {})
            moments = {key: value[rows].clone() for key, value in state.items() if _is_moment(value, parameter)}
            held.append((parameter, rows, parameter.detach()[rows].clone(), moments))
        return held

    def _release_absent_critics(self, held: list[tuple]) -> None:
        """After the step: the saved rows written back (moments the step created, none before, back to zero)."""
        with th.no_grad():
            for parameter, rows, data, moments in held:
                parameter[rows] = data
                for key, value in self.policy.optimizer.state.get(parameter, {}).items():
                    if _is_moment(value, parameter):
                        value[rows] = moments[key] if key in moments else 0.0

    def _log_join_value_quality(self) -> np.ndarray | None:
        """
        How well each value output predicts its agent's return where the agent appears (alive at a step, absent
        at the step before in the same env: a join or a return after an absence): ``train/join_explained_variance_i``
        over the rollout's such steps (two at least), their mean ``train/join_explained_variance`` and their number
        ``train/join_steps``. Before the update: the values are those the rollout was collected with.

        :return: (n_critics,) which agents were absent from the whole rollout (None for a single critic)
        """
        buffer = self.rollout_buffer
        if self.n_value_outputs != self.n_critics or self.n_critics < 2:
            return None
        alive = buffer.alive > 0.5  # (steps, envs, agents), before get() flattens it
        joins = alive[1:] & ~alive[:-1]
        if joins.any():
            values, returns, scores = buffer.values[1:], buffer.returns[1:], []
            for i in range(self.n_critics):
                mask = joins[..., i]
                if mask.sum() >= 2:
                    score = explained_variance(values[..., i][mask], returns[..., i][mask])
                    if np.isfinite(score):
                        self.logger.record(f"train/join_explained_variance_{i}", float(score))
                        scores.append(score)
            if scores:
                self.logger.record("train/join_explained_variance", float(np.mean(scores)))
            self.logger.record("train/join_steps", int(joins.sum()))
        return ~alive.any(axis=(0, 1))

    def _absent_values_probe(self, absent: np.ndarray, size: int = 4096) -> tuple | None:
        """Before the update, with some agent absent from the whole rollout: up to ``size`` of the rollout's
        observations, the absent agents' columns and their values now (for :meth:`_log_absent_value_drift`)."""
        columns = np.flatnonzero(absent)
        if len(columns) == 0:
            return None
        observations = self.rollout_buffer.observations  # (steps, envs, ...), before get() flattens it
        if isinstance(observations, dict):
            probe = {
                key: obs_as_tensor(value.reshape(-1, *value.shape[2:])[:size], self.device)
                for key, value in observations.items()
            }
        else:
            probe = obs_as_tensor(observations.reshape(-1, *observations.shape[2:])[:size], self.device)
        with th.no_grad():
            return probe, columns, self.policy.predict_values(probe)[:, columns]

    def _log_absent_value_drift(self, probe: Any, columns: np.ndarray, before: th.Tensor) -> None:
        """
        ``train/absent_value_drift``: how far the update moved the values of the agents absent from the whole
        rollout (mean absolute change on the rollout's observations, in the reward's units, over those agents).
        Zero for a multi critic with ``freeze_absent_critics``; a hybrid or shared critic moves them through the
        parameters it shares.
        """
        with th.no_grad():
            after = self.policy.predict_values(probe)[:, columns]
        self.logger.record("train/absent_value_drift", float((after - before).abs().mean()))

    def _update_value_normalizer(self, use_masks: bool) -> None:
        """With ``normalize_value``: add the rollout's returns to the value statistics (each output's alive steps)."""
        normalizer = getattr(self.policy, "value_normalizer", None)
        if normalizer is None:
            return
        buffer = self.rollout_buffer
        returns = th.as_tensor(buffer.returns.reshape(-1, self.n_value_outputs), device=self.device)
        mask = None
        if use_masks and self.critic != "single":
            mask = th.as_tensor(buffer.alive.reshape(-1, self.n_critics), device=self.device)
        normalizer.update(returns, mask)
        self.logger.record("train/value_norm_mean", float(normalizer.mean.mean()))
        self.logger.record("train/value_norm_std", float(normalizer.std.mean()))

    @staticmethod
    def _value_losses(returns: th.Tensor, values_pred: th.Tensor, alive: th.Tensor | None) -> th.Tensor:
        """Mean squared error of each critic, over the steps where its agent acted: shape (n_value_outputs,)."""
        if alive is not None:
            return (((values_pred - returns) ** 2) * alive).sum(dim=0) / alive.sum(dim=0).clamp(min=1.0)
        if returns.shape[1] == 1:
            # The same op as SB3's PPO, so that critic="single" reproduces it bit for bit.
            return F.mse_loss(returns.flatten(), values_pred.flatten()).reshape(1)
        return ((values_pred - returns) ** 2).mean(dim=0)

    def learn(  # type: ignore[override]
        self: SelfMultiCriticPPO,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1,
        tb_log_name: str = "MultiCriticPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMultiCriticPPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
