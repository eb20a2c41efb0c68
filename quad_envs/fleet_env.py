"""The Bullet env of a fleet: one :class:`~quad_envs.fleet_task.FleetTask` env whose drones Bullet moves."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from quad_envs.bullet import PARKING, BulletPhysics
from quad_envs.checks import check_choice
from quad_envs.fleet_task import ACTION_MODELS, COLLISION_MODES, OBS_PER_DRONE, FleetTask
from quad_envs.model import QuadrotorModel
from quad_envs.rendering import camera_frame

__all__ = ["ACTION_MODELS", "COLLISION_MODES", "OBS_PER_DRONE", "QuadFleetEnv"]


class QuadFleetEnv(gym.Env, EzPickle):
    """
    Base class of the quadcopter envs: ``n_drones`` quadrotors in one PyBullet world, one joint action.

    The task (starts and targets, rewards, observations, events) is :attr:`task_class`'s, run on one env; the
    task's settings and the drones' state read as this env's attributes (``env.n_drones``, ``env.positions``).
    See :class:`quad_envs.MultiQuadNavEnv` for the arguments.

    :param render_mode: ``"rgb_array"``, ``"human"`` (Bullet's GUI) or None
    :param render_size: (width, height) of ``rgb_array`` frames
    :param task_kwargs: the settings of :attr:`task_class`
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 30}
    task_class: type[FleetTask] = FleetTask
    model: QuadrotorModel = FleetTask.model

    def __init__(self, render_mode: str | None = None, render_size: tuple[int, int] = (320, 240), **task_kwargs: Any):
        EzPickle.__init__(self, render_mode=render_mode, render_size=render_size, **task_kwargs)
        check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        self.render_mode, self.render_size = render_mode, tuple(render_size)
        task = self.task_class(1, None, **task_kwargs)  # the settings are checked before Bullet starts
        task.physics = BulletPhysics(
            self.model, task.n_drones, task.physics_hz, task.drag_coefficient, gui=render_mode == "human"
        )
        self.task = task
        self.action_space, self.observation_space, self.reward_space = (
            task.action_space,
            task.observation_space,
            task.reward_space,
        )
        self._target_markers: list[int] | None = None

    def __getattr__(self, name: str) -> Any:
        """The task's settings (``n_drones``, ``safety_radius``, ...) as the env's own."""
        task = self.__dict__.get("task")
        if task is None or name.startswith("__"):
            raise AttributeError(name)
        return getattr(task, name)

    # ------------------------------------------------------------------ state of the one env

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) drone positions (zeros for drones not alive)."""
        return self.task.state[0, :, 0:3]

    @property
    def velocities(self) -> np.ndarray:
        """(n, 3) world-frame drone velocities."""
        return self.task.state[0, :, 7:10]

    @property
    def quaternions(self) -> np.ndarray:
        """(n, 4) xyzw drone orientations."""
        return self.task.state[0, :, 3:7]

    @property
    def alive(self) -> np.ndarray:
        """(n,) which drones fly."""
        return self.task.alive[0]

    @property
    def targets(self) -> np.ndarray:
        """(n, 3) the drones' targets."""
        return self.task.targets[0]

    @property
    def starts(self) -> np.ndarray:
        """(n, 3) the drones' starts."""
        return self.task.starts[0]

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """
        Start an episode: new starts and targets (``options["starts"]`` / ``options["targets"]``, (n, 3) arrays,
        replace the drawn ones), the drones at rest and level at their starts, a new wind.
        """
        super().reset(seed=seed)
        self.task.reset([0], [self.np_random], options)
        if self._target_markers is not None:
            self._move_target_markers()
        return self.task.flat_observation()[0], self._one_env_info(self.task.reset_info(), done=False)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        rewards, terminated, truncated, info = self.task.step(np.asarray(action)[None], [self.np_random])
        info = self._one_env_info(info, done=bool(terminated[0] or truncated[0]))
        if self.render_mode == "human":
            self.render()
        return self.task.flat_observation()[0], float(rewards[0].sum()), bool(terminated[0]), bool(truncated[0]), info

    def _one_env_info(self, info: dict[str, Any], done: bool) -> dict[str, Any]:
        """The task's info of env 0, with ``collision_pairs`` listed and ``is_success`` at the episode's end only."""
        info = {key: value[0] for key, value in info.items()}
        close = np.flatnonzero(info.pop("pair_collided"))
        info["collision_pairs"] = list(zip(self.task.pair_rows[close].tolist(), self.task.pair_cols[close].tolist()))
        success = info.pop("is_success", None)
        if done and success is not None:
            info["is_success"] = bool(success)
        return info

    # ------------------------------------------------------------------ rendering

    def _move_target_markers(self) -> None:
        import pybullet as p

        # the target of a drone that is not in the arena is not drawn
        targets = np.where(self.alive[:, None], self.targets, PARKING + [0.0, 10.0, 0.0])
        for marker, target in zip(self._target_markers, targets):  # type: ignore[arg-type]
            p.resetBasePositionAndOrientation(
                marker, target.tolist(), (0, 0, 0, 1), physicsClientId=self.task.physics.fleet.client
            )

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: an (h, w, 3) uint8 frame from Bullet's TinyRenderer; ``"human"``: the GUI shows it."""
        import pybullet as p

        cid = self.task.physics.fleet.client
        if self._target_markers is None:
            shape = p.createVisualShape(p.GEOM_SPHERE, radius=0.04, rgbaColor=[0.9, 0.1, 0.1, 0.6], physicsClientId=cid)
            self._target_markers = [p.createMultiBody(0, -1, shape, t.tolist(), physicsClientId=cid) for t in self.targets]
        if self._changes:
            self._move_target_markers()
        if self.render_mode != "rgb_array":
            return None
        reach = self.arena_half_width
        return camera_frame(cid, self.render_size, eye=(0.0, -2.6 * reach, 2.2 * reach), look_at=(0.0, 0.0, 0.8))

    def close(self) -> None:
        if "task" in self.__dict__:
            self.task.physics.close()
