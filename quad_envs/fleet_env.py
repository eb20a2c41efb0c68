"""The shared machinery of the quadcopter envs: physics stepping, action models, observations, collisions."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from quad_envs.bullet import BulletFleet
from quad_envs.controllers import VelocityController, rotation_matrices
from quad_envs.model import QuadrotorModel
from quad_envs.wind import WIND_MODES, WindModel

ACTION_MODELS = ("motor", "direction")
COLLISION_MODES = ("end", "remove")
COLLISION_MODELS = ("sphere", "bullet", "both")
OBS_PER_DRONE = 15


class QuadFleetEnv(gym.Env, EzPickle):
    """
    Base class of the quadcopter envs: ``n_drones`` quadrotors in one PyBullet world, one joint action.

    Subclasses draw starts and targets (:meth:`_draw_starts_and_targets`) and give the per-drone reward
    terms (:meth:`_reward_terms`). See :class:`quad_envs.MultiQuadNavEnv` for the arguments.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 30}
    model = QuadrotorModel()
    target_radius = 0.15  # m: a drone closer than this to its target is at its target

    def __init__(
        self,
        n_drones: int = 4,
        action_model: str = "direction",
        physics_hz: int = 240,
        control_hz: int = 30,
        episode_seconds: float = 8.0,
        wind: str = "none",
        wind_strength: float = 0.5,
        drag_coefficient: float = 0.03,
        collision_mode: str = "end",
        collision_model: str = "both",
        safety_radius: float = 0.1,
        join_steps: list[int] | None = None,
        arena_half_width: float | None = None,
        arena_height: float = 3.0,
        max_speed: float = 1.0,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (320, 240),
    ):
        EzPickle.__init__(  # by keyword, so that subclasses with other positional arguments unpickle too
            self, n_drones=n_drones, action_model=action_model, physics_hz=physics_hz, control_hz=control_hz,
            episode_seconds=episode_seconds, wind=wind, wind_strength=wind_strength, drag_coefficient=drag_coefficient,
            collision_mode=collision_mode, collision_model=collision_model, safety_radius=safety_radius,
            join_steps=join_steps, arena_half_width=arena_half_width, arena_height=arena_height, max_speed=max_speed,
            render_mode=render_mode, render_size=render_size,
        )
        _check_choice("action_model", action_model, ACTION_MODELS)
        _check_choice("wind", wind, WIND_MODES)
        _check_choice("collision_mode", collision_mode, COLLISION_MODES)
        _check_choice("collision_model", collision_model, COLLISION_MODELS)
        _check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        if not isinstance(n_drones, (int, np.integer)) or isinstance(n_drones, bool) or n_drones < 1:
            raise ValueError(f"n_drones must be a positive integer, got {n_drones!r}")
        for name, rate in (("physics_hz", physics_hz), ("control_hz", control_hz)):
            if not isinstance(rate, (int, np.integer)) or rate < 1:
                raise ValueError(f"{name} must be a positive integer, got {rate!r}")
        if physics_hz % control_hz != 0:
            raise ValueError(
                f"physics_hz={physics_hz} must be a multiple of control_hz={control_hz} (e.g. 240 and 30, 48 or 240)"
            )
        for name, value in (("episode_seconds", episode_seconds), ("safety_radius", safety_radius), ("max_speed", max_speed),
                            ("arena_height", arena_height)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not np.isfinite(drag_coefficient) or drag_coefficient < 0:
            raise ValueError(f"drag_coefficient must be a finite number >= 0, got {drag_coefficient!r}")

        n = int(n_drones)
        self.n_drones = n
        self.action_model = action_model
        self.physics_hz, self.control_hz = int(physics_hz), int(control_hz)
        self.substeps = self.physics_hz // self.control_hz
        self.max_episode_steps = max(1, int(round(episode_seconds * self.control_hz)))
        self.drag_coefficient = float(drag_coefficient)
        self.collision_mode, self.collision_model = collision_mode, collision_model
        self.safety_radius = float(safety_radius)
        self.arena_half_width = float(1.0 + 0.25 * np.sqrt(n) if arena_half_width is None else arena_half_width)
        self.arena_height = float(arena_height)
        self.render_mode, self.render_size = render_mode, tuple(render_size)
        self.join_steps = np.zeros(n, dtype=int) if join_steps is None else np.asarray(join_steps, dtype=int)
        if self.join_steps.shape != (n,) or np.any(self.join_steps < 0):
            raise ValueError(f"join_steps must give {n} step numbers >= 0 (0: present from the start), got {join_steps!r}")

        self.action_dim = 4 if action_model == "motor" else 3
        self.action_space = spaces.Box(-1.0, 1.0, (n * self.action_dim,), dtype=np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, (n * OBS_PER_DRONE,), dtype=np.float32)
        self.reward_space = spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32)

        self._fleet = BulletFleet(n, self.model, self.physics_hz, gui=render_mode == "human")
        self._controller = VelocityController(self.model, n, max_speed=max_speed)
        self._wind = WindModel(wind, wind_strength, n)
        self._target_markers: list[int] | None = None
        self._obs_scale = np.concatenate([
            [self.arena_half_width] * 2 + [self.arena_height], [3.0] * 3, [np.pi] * 3, [10.0] * 3,
            [2.0 * self.arena_half_width] * 2 + [self.arena_height],
        ])
        self._inverse_obs_scale = 1.0 / self._obs_scale
        self._pair_rows, self._pair_cols = np.triu_indices(n, k=1)
        self.alive = np.zeros(n, dtype=bool)
        self.targets = np.zeros((n, 3))
        self.starts = np.zeros((n, 3))
        self._state = np.zeros((n, 13))  # per drone: position, xyzw quaternion, velocity, angular velocity
        self._rotor_thrust = np.zeros((n, 4))
        self._steps = 0
        self._distance = np.zeros(n)

    # ------------------------------------------------------------------ task hooks

    def _draw_starts_and_targets(self) -> tuple[np.ndarray, np.ndarray]:
        """Start and target positions of every drone for a new episode, (n, 3) each."""
        raise NotImplementedError

    def _reward_terms(self, previous_distance: np.ndarray, events: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """
        Per-drone reward terms of one step (each of shape (n,)); they are summed per drone.

        :param previous_distance: (n,) distances to the targets before the step (``self._distance``: after)
        :param events: ``collided`` and ``crashed``, (n,) booleans; ``pair_distance``, the distances of the pairs
            ``(self._pair_rows, self._pair_cols)``
        """
        raise NotImplementedError

    # ------------------------------------------------------------------ state

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) drone positions (zeros for drones not alive)."""
        return self._state[:, 0:3]

    @property
    def velocities(self) -> np.ndarray:
        """(n, 3) world-frame drone velocities."""
        return self._state[:, 7:10]

    @property
    def quaternions(self) -> np.ndarray:
        """(n, 4) xyzw drone orientations."""
        return self._state[:, 3:7]

    def _target_distance(self) -> np.ndarray:
        return np.sqrt(((self.targets - self.positions) ** 2).sum(axis=1))

    def _read_state(self) -> None:
        self._state = self._fleet.states(self._active())

    def _active(self) -> list[int]:
        """Indices of the drones that fly."""
        return list(range(self.n_drones)) if self.alive.all() else np.flatnonzero(self.alive).tolist()

    def _cos_tilt(self) -> np.ndarray:
        """Cosine of the angle between body z and world z per drone."""
        quat = self._state[:, 3:5]
        return 1.0 - 2.0 * (quat**2).sum(axis=1)

    def _tilt(self) -> np.ndarray:
        """Angle between body z and world z per drone, rad."""
        return np.arccos(np.minimum(np.maximum(self._cos_tilt(), -1.0), 1.0))

    def _observation(self) -> np.ndarray:
        state = self._state
        x, y, z, w = state[:, 3], state[:, 4], state[:, 5], state[:, 6]
        obs = np.empty((self.n_drones, OBS_PER_DRONE))
        obs[:, 0:3] = state[:, 0:3]
        obs[:, 3:6] = state[:, 7:10]
        obs[:, 6] = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))  # roll
        obs[:, 7] = np.arcsin(np.minimum(np.maximum(2.0 * (w * y - z * x), -1.0), 1.0))  # pitch
        obs[:, 8] = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))  # yaw
        obs[:, 9:12] = state[:, 10:13]
        obs[:, 12:15] = self.targets - state[:, 0:3]
        obs *= self._inverse_obs_scale
        if not self.alive.all():
            obs[~self.alive] = 0.0
        np.minimum(np.maximum(obs, -1.0, out=obs), 1.0, out=obs)
        return obs.astype(np.float32).reshape(-1)

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """
        Start an episode: new starts and targets (``options["starts"]`` / ``options["targets"]``, (n, 3) arrays,
        replace the drawn ones), the drones at rest and level at their starts, a new wind.
        """
        super().reset(seed=seed)
        self.starts, self.targets = self._draw_starts_and_targets()
        for key in ("starts", "targets"):
            if options is not None and options.get(key) is not None:
                value = np.asarray(options[key], dtype=float)
                if value.shape != (self.n_drones, 3) or not np.all(np.isfinite(value)):
                    raise ValueError(f"options[{key!r}] must be {self.n_drones} finite positions, shape ({self.n_drones}, 3), got {value.shape}")
                setattr(self, key, value)
        self.alive = self.join_steps == 0
        for i in range(self.n_drones):
            if self.alive[i]:
                self._fleet.place(i, self.starts[i])
            else:
                self._fleet.park(i)
        self._steps = 0
        self._wind.reset(self.np_random)
        self._read_state()
        self._controller.reset(self.positions)
        self._distance = self._target_distance()
        self._rotor_thrust = np.zeros((self.n_drones, 4))
        if self._target_markers is not None:
            self._move_target_markers()
        empty = np.zeros(self.n_drones)
        return self._observation(), self._info(np.zeros(self.n_drones, dtype=np.float32), {}, empty.astype(bool), [], empty.astype(bool))

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action has shape {action.shape}, expected {self.action_space.shape}")
        if not np.isfinite(action).all():
            raise ValueError(f"action contains NaN or inf: {action.tolist()}")
        commands = np.minimum(np.maximum(action, -1.0), 1.0).reshape(self.n_drones, self.action_dim)
        previous_distance = self._distance
        was_alive = self.alive.copy()

        wind = self._wind.step(1.0 / self.control_hz, self.np_random)
        active = self._active()
        fleet = self._fleet
        if self.action_model == "motor":
            # Rotor thrusts and the aerodynamic force are held over the control period, applied every substep.
            self._rotor_thrust = self.model.rotor_thrust(commands)
            forces, torques = self._body_wrench(wind, rotation_matrices(self.quaternions))
            for _ in range(self.substeps):
                fleet.apply(active, forces, torques)
                fleet.step()
            self._read_state()
        else:
            # The firmware: outer loop at the control rate, attitude loop at the physics rate.
            self._controller.plan(commands, 1.0 / self.control_hz, self.positions, self.velocities)
            for _ in range(self.substeps):
                rot = rotation_matrices(self.quaternions)
                self._rotor_thrust = self._controller.rotor_thrusts(rot, self._state[:, 10:13])
                forces, torques = self._body_wrench(wind, rot)
                fleet.apply(active, forces, torques)
                fleet.step()
                self._read_state()
        self._steps += 1
        self._distance = self._target_distance()

        pair_distance = self._pair_distances()
        collided, pairs = self._collisions(pair_distance)
        crashed = self._crashes()
        events = dict(collided=collided, crashed=crashed, pair_distance=pair_distance)
        terms = self._reward_terms(previous_distance, events)
        if not was_alive.all():
            terms = {name: np.where(was_alive, value, 0.0) for name, value in terms.items()}
        rewards = sum(terms.values(), np.zeros(self.n_drones)).astype(np.float32)

        if self.collision_mode == "end":
            terminated = bool(collided.any() or crashed.any())
        else:
            for i in np.flatnonzero(collided | crashed):
                self.alive[i] = False
                self._fleet.park(i)
            terminated = not self.alive.any() and not np.any(self.join_steps > self._steps)
        joining = np.flatnonzero(self.join_steps == self._steps) if self._steps > 0 else []
        for i in joining:
            if not terminated:
                self.alive[i] = True
                self._fleet.place(i, self.starts[i])
        if len(joining):
            self._read_state()
            self._distance = self._target_distance()
            self._controller.reset(self.positions, np.isin(np.arange(self.n_drones), joining))
        truncated = self._steps >= self.max_episode_steps
        info = self._info(rewards, terms, collided, pairs, crashed)
        if terminated or truncated:
            info["is_success"] = bool(np.all(info["at_target"] | ~self.alive)) and not collided.any() and self.alive.any()
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(rewards.sum()), terminated, truncated, info

    def _body_wrench(self, wind: np.ndarray, rot: np.ndarray) -> tuple[list, list]:
        """
        Body-frame force (rotor thrust plus airspeed drag ``drag_coefficient (wind - v)``) and torque per drone.

        :param wind: (n, 3) wind velocity, m/s
        :param rot: (n, 3, 3) body-to-world rotations
        :return: lists of per-drone [x, y, z] forces and torques, for :meth:`BulletFleet.apply`
        """
        thrust, torque = self.model.wrench(self._rotor_thrust)
        force = np.zeros((self.n_drones, 3))
        force[:, 2] = thrust
        if self.drag_coefficient > 0:
            aero = self.drag_coefficient * (wind - self.velocities)
            force += np.matmul(aero[:, None, :], rot)[:, 0]
        return force.tolist(), torque.tolist()

    def _pair_distances(self) -> np.ndarray:
        """Distance between the drones of each pair ``(self._pair_rows[p], self._pair_cols[p])``, m."""
        pos = self.positions
        return np.sqrt(((pos[self._pair_rows] - pos[self._pair_cols]) ** 2).sum(axis=1))

    def _collisions(self, pair_distance: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """Drones that collided this step (sphere model and/or Bullet contacts) and the colliding pairs."""
        pairs: set[tuple[int, int]] = set()
        if self.collision_model in ("sphere", "both") and self.n_drones > 1:
            rows, cols = self._pair_rows, self._pair_cols
            close = np.flatnonzero((pair_distance < 2.0 * self.safety_radius) & self.alive[rows] & self.alive[cols])
            pairs.update(zip(rows[close].tolist(), cols[close].tolist()))
        if self.collision_model in ("bullet", "both"):
            pairs.update(self._fleet.contacts()[0])
        collided = np.zeros(self.n_drones, dtype=bool)
        for i, j in pairs:
            collided[[i, j]] = True
        return collided & self.alive, sorted(pairs)

    def _crashes(self) -> np.ndarray:
        """Drones on the ground, out of the arena, flipped or with a non-finite state."""
        pos = self.positions
        inside = (np.abs(pos[:, :2]).max(axis=1) <= self.arena_half_width) & (pos[:, 2] <= self.arena_height)
        flying = (pos[:, 2] >= self.model.collision_radius + 0.02) & (self._cos_tilt() >= 0.0)
        return self.alive & ~(inside & flying & np.isfinite(self._state).all(axis=1))

    def _info(self, rewards, terms, collided, pairs, crashed) -> dict[str, Any]:
        distance = self._distance
        info = {
            "reward_vector": np.asarray(rewards, dtype=np.float32),
            "reward_terms": terms,
            "alive": self.alive.copy(),
            "collided": np.asarray(collided, dtype=bool),
            "collision_pairs": pairs,
            "crashed": np.asarray(crashed, dtype=bool),
            "distance_to_target": distance,
            "at_target": self.alive & (distance < self.target_radius),
            "positions": self.positions.copy(),
            "rotor_rpm": self.model.rpm(self._rotor_thrust),
            "wind": self._wind.velocity.copy(),
        }
        for name, value in terms.items():
            info[f"reward_{name}"] = value
        return info

    # ------------------------------------------------------------------ rendering

    def _move_target_markers(self) -> None:
        import pybullet as p

        for marker, target in zip(self._target_markers, self.targets):  # type: ignore[arg-type]
            p.resetBasePositionAndOrientation(marker, target.tolist(), (0, 0, 0, 1), physicsClientId=self._fleet.client)

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: an (h, w, 3) uint8 frame from Bullet's TinyRenderer; ``"human"``: the GUI shows it."""
        import pybullet as p

        cid = self._fleet.client
        if self._target_markers is None:
            shape = p.createVisualShape(p.GEOM_SPHERE, radius=0.04, rgbaColor=[0.9, 0.1, 0.1, 0.6], physicsClientId=cid)
            self._target_markers = [p.createMultiBody(0, -1, shape, t.tolist(), physicsClientId=cid) for t in self.targets]
        if self.render_mode != "rgb_array":
            return None
        width, height = self.render_size
        reach = self.arena_half_width
        view = p.computeViewMatrix([0.0, -2.6 * reach, 2.2 * reach], [0.0, 0.0, 0.8], [0.0, 0.0, 1.0], physicsClientId=cid)
        proj = p.computeProjectionMatrixFOV(60.0, width / height, 0.05, 50.0, physicsClientId=cid)
        image = p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=cid)[2]
        return np.reshape(np.asarray(image, dtype=np.uint8), (height, width, 4))[:, :, :3]

    def close(self) -> None:
        self._fleet.close()


def _check_choice(name: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        raise ValueError(f"Unknown {name} {value!r}: expected one of {allowed}")
