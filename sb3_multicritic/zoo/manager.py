"""rl_zoo3's experiment manager with two more entry keys, ``vectorization_mode`` and ``info_keys``, and
``--env-kwargs`` merged into the entry's ``env_kwargs`` (rl_zoo3 replaces them whole), and evaluation envs (the
EvalCallback's, the Optuna trials') built with the task's evaluation settings
(:func:`~sb3_multicritic.common.evaluation.evaluation_env_kwargs`: for the fleets, collisions end the episode and no
head-on starts) unless ``--eval-env-kwargs`` is given. The training env
of an entry with ``vectorization_mode: vector_entry_point`` is the id's batched env (``gymnasium.make_vec(...,
"vector_entry_point")`` in :class:`~sb3_multicritic.common.vec_env.GymnasiumVecEnv`, whose per-env info dicts get
the keys ``info_keys``, default all); evaluation envs stay rl_zoo3's (the Bullet env for the quadcopter ids, the
reference physics). ``--trained-agent`` (``-i``) continues a model on a fleet of another size (``--env-kwargs
n_drones:N``, or the entry's): :func:`~sb3_multicritic.resize_fleet` carries its shared actor and shared critic over
(a fleet-size curriculum), taking the entry's settings of how the policy computes (``fast_tanh``,
``slot_chunk_rows``, ``mixed_precision``). The training curve is written as ``progress.csv`` beside the model, and
what it trained with as ``provenance.json`` (:func:`~sb3_multicritic.tools.provenance.provenance`)."""

from typing import Any

from rl_zoo3 import exp_manager
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnv

from sb3_multicritic.common.checkpoints import write_json_atomically
from sb3_multicritic.common.evaluation import evaluation_env_kwargs
from sb3_multicritic.common.vec_env import VECTORIZATION_MODES, make_vec_env_from_id, naming_env_kwargs


class ExperimentManager(exp_manager.ExperimentManager):
    """
    :class:`rl_zoo3.exp_manager.ExperimentManager` reading ``vectorization_mode`` (default ``"sync"``) and
    ``info_keys`` (default None: all).
    """

    vectorization_mode = "sync"
    info_keys = None

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """rl_zoo3's, with the command line's ``--env-kwargs`` merged into the entry's ``env_kwargs`` (a key given on
        the command line wins); the merged settings are the ones trained with and saved in ``config.yml``."""
        if self.env_kwargs and str(self.config).endswith((".yml", ".yaml")):
            from sb3_multicritic.zoo.entry import zoo_env_kwargs

            merged = {**zoo_env_kwargs(self.env_name.gym_id, self.config), **self.env_kwargs}
            self.env_kwargs = merged
            if self._eval_env_kwargs_args is None:
                self.eval_env_kwargs = merged
        return super().read_hyperparameters()

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
        self.vectorization_mode = hyperparams.pop("vectorization_mode", "sync")
        self.info_keys = hyperparams.pop("info_keys", None)
        if self.vectorization_mode not in VECTORIZATION_MODES:
            raise ValueError(
                f"{self.env_name.gym_id}: vectorization_mode={self.vectorization_mode!r}, "
                f"expected one of {VECTORIZATION_MODES}"
            )
        result = super()._preprocess_hyperparams(hyperparams)  # env_kwargs: the entry's, merged with --env-kwargs
        given = self._eval_env_kwargs_args  # else the task's evaluation settings
        self.eval_env_kwargs = dict(given) if given else evaluation_env_kwargs(self.env_name.gym_id, self.env_kwargs)
        return result

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        if eval_env or self.vectorization_mode == "sync":
            with naming_env_kwargs(self.env_name.gym_id, self.eval_env_kwargs if eval_env else self.env_kwargs):
                return super().create_envs(n_envs, eval_env, no_log)
        if self.env_wrapper is not None or self.frame_stack is not None:
            raise ValueError(
                f"{self.env_name.gym_id}: vectorization_mode='vector_entry_point' takes no env_wrapper or "
                "frame_stack (they wrap single envs); use vec_env_wrapper"
            )
        env = make_vec_env_from_id(
            self.env_name.gym_id, n_envs, self.seed, self.env_kwargs, self.vectorization_mode, info_keys=self.info_keys
        )
        if self.vec_env_wrapper is not None:
            env = self.vec_env_wrapper(env)
        return self._maybe_normalize(env, eval_env)

    def learn(self, model: BaseAlgorithm) -> None:
        """rl_zoo3's, with the training curve written as the SB3 logger's ``progress.csv`` in the run's folder when
        no ``--tensorboard-log`` is given (rl_zoo3 alone keeps it only on the standard output)."""
        if self.tensorboard_log is None:
            model.set_logger(configure(self.save_path, ["stdout", "csv"] if self.verbose >= 1 else ["csv"]))
        super().learn(model)

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        """rl_zoo3's, and ``provenance.json`` beside the zip: the resolved arguments, the precision, the versions, the
        CPU and the commit."""
        from sb3_multicritic.tools.provenance import provenance

        super().save_trained_model(model)
        write_json_atomically(f"{self.save_path}/provenance.json", provenance(model))

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        """rl_zoo3's (``policy`` and ``policy_kwargs`` kept from the model), but for ``mcppo`` the entry's
        ``policy_kwargs`` that change how the policy computes, not its parameters (``COMPUTATION_KWARGS``:
        ``fast_tanh``, ``slot_chunk_rows``, ``mixed_precision``), are taken; and a model of another number of agents
        than ``env`` becomes :func:`~sb3_multicritic.resize_fleet` of it, with the entry's arguments."""
        if self.algo != "mcppo":
            return super()._load_pretrained_agent(hyperparams, env)
        from sb3_multicritic import MultiCriticPPO, resize_fleet
        from sb3_multicritic.common.policies import COMPUTATION_KWARGS

        entry = hyperparams.get("policy_kwargs") or {}
        computation = {key: value for key, value in entry.items() if key in COMPUTATION_KWARGS}
        arguments = {key: value for key, value in hyperparams.items() if key not in ("policy", "policy_kwargs")}
        saved = MultiCriticPPO.load(self.trained_agent, device=self.device)
        if saved.observation_space != env.observation_space:
            resized = resize_fleet(
                saved,
                env,
                seed=self.seed,
                tensorboard_log=self.tensorboard_log,
                verbose=self.verbose,
                policy_kwargs=computation,
                **arguments,
            )
            print(f"Loaded the pretrained agent of {saved.n_critics} agents, resized to {resized.n_critics}")
            return resized
        print("Loading pretrained agent" + (f", with the entry's {computation}" if computation else ""))
        return MultiCriticPPO.load(
            self.trained_agent,
            env=env,
            seed=self.seed,
            tensorboard_log=self.tensorboard_log,
            verbose=self.verbose,
            device=self.device,
            custom_objects=dict(policy_kwargs={**saved.policy_kwargs, **computation}),
            **arguments,
        )
