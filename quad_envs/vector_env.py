"""The batched fleet envs: ``num_envs`` fleets stepped as arrays, a Gymnasium ``VectorEnv`` (the ids' vector entry point)."""

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_envs.batched_physics import BatchedPhysics
from quad_envs.fleet_task import FleetTask
from quad_envs.hover import HoverTask
from quad_envs.navigation_task import NavigationTask


class QuadFleetVectorEnv(VectorEnv):
    """
    ``num_envs`` copies of a fleet env in one process, every drone of every env integrated by one compiled loop
    (:class:`~quad_envs.batched_physics.BatchedPhysics`) and the task's logic run once over arrays with an env
    axis. Env e behaves as the Bullet env (``gymnasium.make(id, **kwargs)``) reset with seed ``seed + e``: the same
    draws, observations within the integrators' agreement (``tests/test_batched.py``).

    - ``reset(seed=s)`` seeds env e with ``s + e`` (``seed`` may also be a list, one per env);
      ``options=dict(starts=..., targets=...)`` takes arrays of shape (N, 3) for every env or (E, N, 3).
    - ``step`` returns the summed reward of each env, (E,); the infos are the task's arrays with an env axis
      (``reward_vector`` (E, N), ``alive``, ``at_target``, ``reward_<term>``, ``is_success``, ...).
    - Same-step autoreset (``metadata["autoreset_mode"]``), as Gymnasium defines it: an env whose episode ended is
      reset in the same step, its observation and info rows are the new episode's first; ``info["final_obs"]`` and
      ``info["final_info"]`` hold the last step's, at the rows where ``info["_final_obs"]`` (``_final_info``).

    Bullet contacts and rendering need Bullet: ``collision_model`` must be ``"sphere"`` (the default here) and
    ``render_mode`` None; use ``gymnasium.make(id, ...)`` for those.

    :param num_envs: number of envs, >= 1
    :param render_mode: must be None
    :param task_kwargs: the env's keyword arguments (as for ``gymnasium.make``)
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    task_class: type[FleetTask] = FleetTask

    def __init__(self, num_envs: int, render_mode: str | None = None, **task_kwargs: Any):
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r}: the batched env does not render; render with the Bullet env, "
                "gymnasium.make(env_id, render_mode=...)"
            )
        collision_model = task_kwargs.setdefault("collision_model", "sphere")
        if collision_model != "sphere":
            raise ValueError(
                f"collision_model={collision_model!r} needs Bullet's contacts: the batched env has the sphere "
                "model only; use the Bullet env, gymnasium.make(env_id, ...), for contacts"
            )
        self.task = task = self.task_class(int(num_envs), None, **task_kwargs)
        task.physics = BatchedPhysics(task.model, task.physics_hz, task.drag_coefficient)
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.single_observation_space, self.single_action_space = task.observation_space, task.action_space
        self.observation_space = batch_space(task.observation_space, self.num_envs)
        self.action_space = batch_space(task.action_space, self.num_envs)
        self.reward_space = task.reward_space  # of one env, as the Bullet env's
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]

    def __getattr__(self, name: str) -> Any:
        """The task's settings and arrays (``n_drones``, ``positions`` (E, N, 3), ...) as the env's own."""
        task = self.__dict__.get("task")
        if task is None or name.startswith("__"):
            raise AttributeError(name)
        return getattr(task, name)

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            seeds = [seed + e for e in range(self.num_envs)] if np.isscalar(seed) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} ints (one per env), got {len(seeds)}")
            self._rngs = [np.random.default_rng(s) for s in seeds]
        self.task.reset(range(self.num_envs), self._rngs, options)
        return self.task.flat_observation(), self.task.reset_info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        task = self.task
        rewards, terminated, truncated, info = task.step(actions, self._rngs)
        obs = task.flat_observation()
        done = terminated | truncated
        info["_is_success"] = done  # as the Bullet env: at an episode's end only
        if done.any():
            ended = np.flatnonzero(done)
            final_info = info
            task.reset(ended, [self._rngs[e] for e in ended])
            obs_after = obs.copy()
            obs_after[ended] = task.flat_observation(ended)
            info = task.restarted_info(final_info, ended)
            info.update(final_obs=obs, _final_obs=done, final_info=final_info, _final_info=done)
            obs = obs_after
        return obs, rewards.sum(axis=1), terminated, truncated, info

    def scripted_action(self) -> np.ndarray:
        """(E, N 3) the scripted fleet's actions (navigation only): the behavior-cloning expert, through ``env_method``."""
        if not hasattr(self.task, "scripted_actions"):
            raise AttributeError(f"{type(self).__name__} has no scripted fleet")
        return self.task.scripted_actions()


class MultiQuadNavVectorEnv(QuadFleetVectorEnv):
    """``num_envs`` batched :class:`~quad_envs.MultiQuadNavEnv` (``gymnasium.make_vec("quad_envs/MultiQuadNav-v0", ...)``)."""

    task_class = NavigationTask


class QuadHoverVectorEnv(QuadFleetVectorEnv):
    """``num_envs`` batched :class:`~quad_envs.QuadHoverEnv` (``gymnasium.make_vec("quad_envs/QuadHover-v0", ...)``)."""

    task_class = HoverTask
