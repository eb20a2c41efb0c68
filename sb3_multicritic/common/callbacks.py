"""Callbacks for what the paper measures beyond SB3's own logs (per-agent returns, aggregated reward and
similarity are logged by :class:`~sb3_multicritic.MultiCriticPPO` itself)."""

from collections import deque

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback

from sb3_multicritic.common.type_aliases import StepArraysSource


class InfoRatesCallback(BaseCallback):
    """
    Logs rates of info keys over the last ``window`` episodes: for each ``name: key`` of ``ever``,
    ``rollout/<name>``, the share of episodes in which ``info[key]`` was true (any element) at some step; for
    each of ``at_end``, the mean of ``info[key]`` at the episodes' last steps. The defaults are the quadcopter
    fleets' ``collision_rate`` (from ``info["collided"]``) and ``at_target_rate`` (the share of drones at their
    target when the episode ended, ``info["at_target"]``). SB3 logs ``rollout/success_rate`` itself from
    ``info["is_success"]``. An env whose infos lack a key logs nothing for it.

    :param ever: ``{name: info key}`` of events counted once per episode
    :param at_end: ``{name: info key}`` of values averaged at the episodes' ends
    :param window: number of episodes averaged
    """

    def __init__(
        self,
        ever: dict[str, str] | None = None,
        at_end: dict[str, str] | None = None,
        window: int = 100,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        self.ever = dict(collision_rate="collided") if ever is None else dict(ever)
        self.at_end = dict(at_target_rate="at_target") if at_end is None else dict(at_end)
        self.rates: dict[str, deque] = {name: deque(maxlen=window) for name in (*self.ever, *self.at_end)}
        self._keys = (*self.ever.values(), *self.at_end.values())  # the info keys read
        self._seen: dict[str, np.ndarray] = {}

    def _on_training_start(self) -> None:
        self._seen = {name: np.zeros(self.training_env.num_envs, dtype=bool) for name in self.ever}
        venv = self.training_env.unwrapped
        if isinstance(venv, StepArraysSource):  # it keeps these keys as arrays too, for the fast path
            venv.array_keys = tuple(dict.fromkeys((*venv.array_keys, *self._keys)))

    def _arrays(self) -> dict[str, np.ndarray] | None:
        """The step's info keys in one piece (GymnasiumVecEnv's ``step_arrays``), when they hold every key and no
        wrapper replaced the infos; None: read the per-env infos."""
        venv = self.training_env.unwrapped
        if not isinstance(venv, StepArraysSource) or venv.step_infos is not self.locals["infos"]:
            return None
        arrays = venv.step_arrays
        return arrays if all(key in arrays for key in self._keys) else None

    def _on_step(self) -> bool:
        arrays = self._arrays()
        if arrays is not None:  # the same counts as the loop below, without a Python loop over the envs
            for name, key in self.ever.items():
                self._seen[name] |= arrays[key].reshape(len(arrays[key]), -1).any(axis=1)
            for idx in np.flatnonzero(self.locals["dones"]):
                for name in self.ever:
                    self.rates[name].append(float(self._seen[name][idx]))
                    self._seen[name][idx] = False
                for name, key in self.at_end.items():
                    self.rates[name].append(float(np.mean(arrays[key][idx])))
            return True
        for idx, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"])):
            for name, key in self.ever.items():
                if key in info:
                    self._seen[name][idx] |= bool(np.any(info[key]))
            if not done:
                continue
            for name, key in self.ever.items():
                if self._seen[name][idx] or key in info:
                    self.rates[name].append(float(self._seen[name][idx]))
                self._seen[name][idx] = False
            for name, key in self.at_end.items():
                if key in info:
                    self.rates[name].append(float(np.mean(info[key])))
        return True

    def _on_rollout_end(self) -> None:
        for name, values in self.rates.items():
            if values:
                self.logger.record(f"rollout/{name}", float(np.mean(values)))


#: The name of earlier releases: :class:`InfoRatesCallback` with its defaults logs the fleets' rates.
FleetMetricsCallback = InfoRatesCallback


class BehaviorCloningCallback(BaseCallback):
    """
    A warm start: before the first rollout, fit the policy's deterministic action to an expert's (behavior cloning).

    The expert is a method of the training envs returning its action in the current state, called through
    ``VecEnv.env_method`` (e.g. :meth:`quad_envs.MultiQuadNavEnv.scripted_action`). ``expert_steps`` transitions
    are collected on the training env, stepped with the expert's action plus Gaussian noise so that the data
    covers the states a clone drifts to (DART, Laskey et al., 2017), and labelled with the noiseless action; then
    ``n_epochs`` of Adam on the mean squared error between the policy's deterministic action and the label. The
    value functions are not trained. The expert's steps are logged as ``pretrain/expert_steps``, not counted in
    ``num_timesteps``. A model that was cloned or updated already (resumed from a checkpoint, loaded) is not cloned
    again.

    :param expert_method: name of the env method that returns the expert's action
    :param expert_steps: expert transitions to collect, all envs together
    :param noise_std: standard deviation of the noise on the executed actions, in units of half the action range
    :param n_epochs: passes over the collected transitions
    :param batch_size: minibatch size
    :param learning_rate: Adam's learning rate for the cloning
    :param log_std: if given, the policy's ``log_std`` after cloning: the exploration noise PPO starts from
    :param value_warmup_steps: for this many env steps after the cloning, PPO's updates train the value functions
        only (the actor frozen), so that the clone is not updated with the advantages of untrained critics; the
        warm-up's end is saved with the model (``model.value_warmup_until``), so that a training resumed from a
        checkpoint keeps the actor frozen up to the same step
    """

    def __init__(
        self,
        expert_method: str = "scripted_action",
        expert_steps: int = 40_000,
        noise_std: float = 0.3,
        n_epochs: int = 30,
        batch_size: int = 256,
        learning_rate: float = 1e-3,
        log_std: float | None = None,
        value_warmup_steps: int = 0,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        for name, value, least in (
            ("expert_steps", expert_steps, 1),
            ("n_epochs", n_epochs, 1),
            ("batch_size", batch_size, 1),
            ("value_warmup_steps", value_warmup_steps, 0),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"BehaviorCloningCallback: {name} must be an integer >= {least}, got {value!r}")
        if not noise_std >= 0 or not learning_rate > 0:
            raise ValueError(
                "BehaviorCloningCallback: expected noise_std >= 0 and learning_rate > 0, "
                f"got {noise_std!r} and {learning_rate!r}"
            )
        self.expert_method, self.expert_steps, self.noise_std = expert_method, expert_steps, float(noise_std)
        self.n_epochs, self.batch_size, self.learning_rate, self.log_std = n_epochs, batch_size, float(learning_rate), log_std
        self.value_warmup_steps = value_warmup_steps
        self._warmup_until = -1  # num_timesteps up to which the actor stays frozen
        #: transitions cloned by the last training start (0: the model had been updated, nothing cloned)
        self.cloned_steps = 0
        #: mean squared error of each epoch
        self.losses: list[float] = []

    def _on_training_start(self) -> None:
        # A model resumed from a checkpoint carries the end of its warm-up (saved with it): the actor stays frozen
        # for exactly the steps it would have been in the uninterrupted training.
        self.cloned_steps, self._warmup_until = 0, int(getattr(self.model, "value_warmup_until", -1))
        if self.model._n_updates > 0 or self._warmup_until >= 0:  # updated, or cloned before its first update
            return
        if self.log_std is not None and not isinstance(getattr(self.model.policy, "log_std", None), th.nn.Parameter):
            raise ValueError(
                f"BehaviorCloningCallback: log_std={self.log_std} given, but {type(self.model.policy).__name__} has no log_std"
            )
        if self.verbose >= 1:
            print(f"behavior cloning: collecting {self.expert_steps:,} steps of the expert {self.expert_method!r}")
        observations, labels = self._collect()
        self._fit(observations, labels)
        if self.log_std is not None:
            with th.no_grad():
                self.model.policy.log_std.fill_(self.log_std)
        self.cloned_steps = len(observations)
        self._warmup_until = self.model.value_warmup_until = self.model.num_timesteps + self.value_warmup_steps
        self.logger.record("pretrain/expert_steps", self.cloned_steps)
        self.logger.record("pretrain/bc_loss", self.losses[-1])

    def _collect(self) -> tuple[np.ndarray, np.ndarray]:
        env, model = self.training_env, self.model
        if not isinstance(model.observation_space, spaces.Box) or not isinstance(model.action_space, spaces.Box):
            raise ValueError(
                "BehaviorCloningCallback needs Box observation and action spaces, "
                f"got {model.observation_space} and {model.action_space}"
            )
        if not env.has_attr(self.expert_method):
            raise ValueError(
                f"BehaviorCloningCallback: the training env has no method {self.expert_method!r} "
                f"(expected an env method returning the expert's action, e.g. MultiQuadNavEnv.scripted_action)"
            )
        low, high = model.action_space.low, model.action_space.high
        rng = np.random.default_rng(model.seed)
        observations, labels = [], []
        obs, dones = model._last_obs, model._last_episode_starts
        for _ in range(-(-self.expert_steps // env.num_envs)):
            actions = np.asarray(env.env_method(self.expert_method), dtype=np.float32)
            if actions.shape != (env.num_envs, *model.action_space.shape):
                raise ValueError(
                    f"BehaviorCloningCallback: {self.expert_method}() returned actions of shape {actions.shape[1:]}, "
                    f"expected the action space's {model.action_space.shape}"
                )
            actions = np.clip(actions, low, high)
            observations.append(np.asarray(obs).copy())
            labels.append(actions)
            noise = rng.normal(0.0, self.noise_std, actions.shape) * (high - low) / 2
            obs, _, dones, _ = env.step(np.clip(actions + noise, low, high).astype(np.float32))
        model._last_obs, model._last_episode_starts = obs, dones
        return np.concatenate(observations), np.concatenate(labels)

    def _fit(self, observations: np.ndarray, labels: np.ndarray) -> None:
        policy = self.model.policy
        x, y = th.as_tensor(observations, device=policy.device), th.as_tensor(labels, device=policy.device)
        optimizer = th.optim.Adam(policy.parameters(), lr=self.learning_rate)
        policy.set_training_mode(True)
        self.losses = []
        for epoch in range(self.n_epochs):
            total = 0.0
            for batch in th.randperm(len(x), device=policy.device).split(self.batch_size):
                loss = th.nn.functional.mse_loss(policy.get_distribution(x[batch]).mode(), y[batch])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                total += loss.item() * len(batch)
            self.losses.append(total / len(x))
            if self.verbose >= 1 and (epoch + 1) % 10 == 0:
                print(f"behavior cloning: epoch {epoch + 1}/{self.n_epochs}, mean squared error {self.losses[-1]:.4f}")
        policy.set_training_mode(False)

    def _on_rollout_end(self) -> None:
        frozen = self.model.num_timesteps <= self._warmup_until
        for parameter in self._actor_parameters():
            parameter.requires_grad_(not frozen)

    def _on_training_end(self) -> None:
        for parameter in self._actor_parameters():
            parameter.requires_grad_(True)

    def _actor_parameters(self) -> list[th.nn.Parameter]:
        """The parameters of SB3's ActorCriticPolicy that the action distribution depends on."""
        policy = self.model.policy
        modules = [policy.action_net, policy.mlp_extractor.policy_net]
        if not policy.share_features_extractor:
            modules.append(policy.pi_features_extractor)
        log_std = [policy.log_std] if isinstance(getattr(policy, "log_std", None), th.nn.Parameter) else []
        return [parameter for module in modules for parameter in module.parameters()] + log_std

    def _on_step(self) -> bool:
        return True
