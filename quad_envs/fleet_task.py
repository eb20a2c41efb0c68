"""
The task logic of the quadcopter fleets, once, over arrays with an env axis: action models, wind, observations,
collisions, crashes, alive masks and joining, reward terms and info. The physics is a backend's: Bullet for one
env (:class:`quad_envs.bullet.BulletPhysics`), the compiled batch for many
(:class:`quad_envs.batched_physics.BatchedPhysics`); the task is the same whichever steps it.
"""

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from quad_envs.checks import check_choice, check_rates
from quad_envs.controllers import VelocityController
from quad_envs.fleet_dynamics import FleetDynamics
from quad_envs.model import QuadrotorModel
from quad_envs.task_kernels import (
    clipped_commands,
    own_observation,
    reset_rows,
    state_rows,
    step_events,
    step_outcome,
)
from quad_envs.wind import WIND_MODES, WindModel

ACTION_MODELS = ("motor", "direction")
COLLISION_MODES = ("end", "remove")
COLLISION_MODELS = ("sphere", "bullet", "both")
OBS_PER_DRONE = 15
#: The state row of a drone that does not fly (removed or not yet joined): at the origin, level, at rest.
PARKED_ROW = np.array([0.0] * 6 + [1.0] + [0.0] * 6)
#: The info's keys that describe the state (:meth:`FleetTask.state_info`), in the order of ``state_rows``' ``out``.
STATE_KEYS = ("alive", "distance_to_target", "at_target", "positions", "rotor_rpm", "wind")


class FleetTask:
    """
    ``n_envs`` fleets of ``n_drones`` quadrotors: the settings of the fleet envs and their logic over arrays of
    shape (E, N, ...). Subclasses draw starts and targets (:meth:`draw_starts_and_targets`), give the per-drone
    reward terms (:meth:`reward_terms`) and may extend the observation (:meth:`observation`). See
    :class:`quad_envs.MultiQuadNavEnv` for the arguments.

    :param n_envs: number of envs (1 for the Bullet env)
    :param physics: the backend that moves the drones, with ``place(e, i, position)``, ``park(e, i)``,
        ``place_fleets(envs, starts, present)``, ``advance_motor``, ``advance_direction`` and ``contact_pairs(e)``
        (see :class:`quad_envs.bullet.BulletPhysics`)
    """

    model = QuadrotorModel()
    target_radius = 0.15  # m: a drone closer than this to its target is at its target

    def __init__(
        self,
        n_envs: int,
        physics: Any,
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
        join_window: Sequence[float] | None = None,
        fixed_drones: int = 1,
        hold_seconds: float | None = None,
        absence_seconds: Sequence[float] | None = None,
        service_seconds: Sequence[float] = (8.0, 24.0),
        absence_seed: int = 0,
        arena_half_width: float | None = None,
        arena_height: float = 3.0,
        max_speed: float = 1.0,
    ):
        self.validate(
            n_drones=n_drones,
            action_model=action_model,
            physics_hz=physics_hz,
            control_hz=control_hz,
            episode_seconds=episode_seconds,
            wind=wind,
            drag_coefficient=drag_coefficient,
            collision_mode=collision_mode,
            collision_model=collision_model,
            safety_radius=safety_radius,
            arena_height=arena_height,
            max_speed=max_speed,
        )
        n = self.n_drones = int(n_drones)
        self.n_envs = int(n_envs)
        self.physics = physics
        self.action_model = action_model
        self.physics_hz, self.control_hz = int(physics_hz), int(control_hz)
        self.substeps = self.physics_hz // self.control_hz
        self.max_episode_steps = max(1, int(round(episode_seconds * self.control_hz)))
        self.drag_coefficient = float(drag_coefficient)
        self.collision_mode, self.collision_model = collision_mode, collision_model
        self.safety_radius = float(safety_radius)
        #: m between two drones' centres at which the sphere model counts a collision (a task may add a margin)
        self.collision_distance = 2.0 * self.safety_radius
        #: m from every drone present that a drone joining needs at its start (else it starts elsewhere)
        self.spawn_separation = self.collision_distance
        self.arena_half_width = float(1.0 + 0.25 * np.sqrt(n) if arena_half_width is None else arena_half_width)
        self.arena_height = float(arena_height)
        self.join_steps = np.zeros(n, dtype=int) if join_steps is None else np.asarray(join_steps, dtype=int)
        if self.join_steps.shape != (n,) or np.any(self.join_steps < 0):
            raise ValueError(f"join_steps must give {n} step numbers >= 0 (0: present from the start), got {join_steps!r}")
        self.dynamics = FleetDynamics(
            n, self.control_hz, join_window, fixed_drones, hold_seconds, absence_seconds, service_seconds, absence_seed
        )
        if join_steps is not None and self.dynamics.join_window is not None:
            raise ValueError("join_steps and join_window both set the drones' join times: give one of them")
        # the fleet can change other than by removals: drones join, leave at their targets or go out of service
        self._changes = bool(self.join_steps.any()) or self.dynamics.active

        self.action_dim = 4 if action_model == "motor" else 3
        self._half_max_thrust = 0.5 * self.model.max_rotor_thrust  # as QuadrotorModel.rotor_thrust computes it
        self.action_space = spaces.Box(-1.0, 1.0, (n * self.action_dim,), dtype=np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, (n * OBS_PER_DRONE,), dtype=np.float32)
        self.reward_space = spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32)

        E = self.n_envs
        self.controller = VelocityController(self.model, E * n, max_speed=max_speed)
        self.wind = WindModel(wind, wind_strength, n, E)
        self._inverse_obs_scale = 1.0 / np.concatenate(
            [
                [self.arena_half_width] * 2 + [self.arena_height],
                [3.0] * 3,
                [np.pi] * 3,
                [10.0] * 3,
                [2.0 * self.arena_half_width] * 2 + [self.arena_height],
            ]
        )
        self.pair_rows, self.pair_cols = np.triu_indices(n, k=1)
        self._pair_index = {pair: p for p, pair in enumerate(zip(self.pair_rows.tolist(), self.pair_cols.tolist()))}
        self._no_contacts = np.zeros((E, len(self.pair_rows)), dtype=bool)
        # (P, N): +1 at both drones of each pair, so that (E, P) @ incidence sums a pair quantity per drone.
        self._incidence = np.zeros((len(self.pair_rows), n))
        self._incidence[np.arange(len(self.pair_rows)), self.pair_rows] = 1.0
        self._incidence[np.arange(len(self.pair_rows)), self.pair_cols] = 1.0
        self.state = np.tile(PARKED_ROW, (E, n, 1))  # per drone: position, xyzw quaternion, velocity, angular velocity
        self.alive = np.zeros((E, n), dtype=bool)
        self.targets = np.zeros((E, n, 3))
        self.starts = np.zeros((E, n, 3))
        self.rotor_thrust = np.zeros((E, n, 4))
        self.steps = np.zeros(E, dtype=int)
        self.clock = 0  # control steps since the env was made (the service schedule's time)
        #: (E, N) per episode: the step each drone joins at; out for the rest of the episode (removed or departed);
        #: departed at its target (counts as at target); has been present; steps it has been at its target
        self.join_step = np.tile(self.join_steps, (E, 1))
        self.finished = np.zeros((E, n), dtype=bool)
        self.departed = np.zeros((E, n), dtype=bool)
        self.entered = np.zeros((E, n), dtype=bool)
        self.held = np.zeros((E, n), dtype=np.int64)
        self._all_envs = np.arange(E)
        self.distance = np.zeros((E, n))
        self._terms: tuple[tuple[str, ...], np.ndarray] = ((), np.zeros((0, E, n)))  # the last step's (rewards)

    @staticmethod
    def validate(
        n_drones,
        action_model,
        physics_hz,
        control_hz,
        episode_seconds,
        wind,
        drag_coefficient,
        collision_mode,
        collision_model,
        safety_radius,
        arena_height,
        max_speed,
    ) -> None:
        """:raises ValueError: naming the first setting that is impossible and what it must be"""
        check_choice("action_model", action_model, ACTION_MODELS)
        check_choice("wind", wind, WIND_MODES)
        check_choice("collision_mode", collision_mode, COLLISION_MODES)
        check_choice("collision_model", collision_model, COLLISION_MODELS)
        if not isinstance(n_drones, (int, np.integer)) or isinstance(n_drones, bool) or n_drones < 1:
            raise ValueError(f"n_drones must be a positive integer, got {n_drones!r}")
        check_rates(physics_hz, control_hz)
        for name, value in (
            ("episode_seconds", episode_seconds),
            ("safety_radius", safety_radius),
            ("max_speed", max_speed),
            ("arena_height", arena_height),
        ):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not np.isfinite(drag_coefficient) or drag_coefficient < 0:
            raise ValueError(f"drag_coefficient must be a finite number >= 0, got {drag_coefficient!r}")

    # ------------------------------------------------------------------ task hooks

    def draw_starts_and_targets(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Start and target positions of every drone of one env for a new episode, (N, 3) each."""
        raise NotImplementedError

    def reward_terms(self, previous_distance: np.ndarray, events: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """
        Per-drone reward terms of one step, each of shape (E, N); they are summed per drone.

        :param previous_distance: (E, N) distances to the targets before the step (``self.distance``: after)
        :param events: ``collided`` and ``crashed``, (E, N) booleans; ``pair_distance``, (E, P) the distances of the
            pairs ``(self.pair_rows, self.pair_cols)``; ``tilt``, (E, N) the angle between body z and world z, rad
        """
        raise NotImplementedError

    def rewards(
        self, previous_distance: np.ndarray, events: dict[str, np.ndarray]
    ) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """
        The step's reward terms (:meth:`reward_terms`, zero for drones not alive) and their sum per drone; a task may
        compute both at once instead.

        :return: the terms' names, the terms (T, E, N) in one array and their sums (E, N) float32
        """
        shape = (self.n_envs, self.n_drones)
        terms = self.reward_terms(previous_distance, events)
        block = np.array([np.broadcast_to(value, shape) for value in terms.values()], dtype=float).reshape(-1, *shape)
        if not self.alive.all():
            block = np.where(self.alive, block, 0.0)
        return tuple(terms), block, sum(block, np.zeros(shape)).astype(np.float32)

    # ------------------------------------------------------------------ state

    @property
    def positions(self) -> np.ndarray:
        """(E, N, 3) drone positions (zeros for drones not alive)."""
        return self.state[..., 0:3]

    @property
    def velocities(self) -> np.ndarray:
        """(E, N, 3) world-frame drone velocities."""
        return self.state[..., 7:10]

    @property
    def quaternions(self) -> np.ndarray:
        """(E, N, 4) xyzw drone orientations."""
        return self.state[..., 3:7]

    def tilt(self) -> np.ndarray:
        """(E, N) angle between body z and world z, rad."""
        return np.arccos(np.clip(1.0 - 2.0 * (self.state[..., 3:5] ** 2).sum(axis=-1), -1.0, 1.0))

    def target_distance(self) -> np.ndarray:
        return np.sqrt(((self.targets - self.positions) ** 2).sum(axis=-1))

    def pair_alive(self) -> np.ndarray:
        """(E, P) whether both drones of each pair fly."""
        return self.alive[:, self.pair_rows] & self.alive[:, self.pair_cols]

    def per_drone(self, pair_values: np.ndarray) -> np.ndarray:
        """(E, N) the sum over the pairs each drone is in of a pair quantity (E, P)."""
        return pair_values @ self._incidence

    def observation(self, envs: np.ndarray | None = None) -> np.ndarray:
        """
        (E, N, D) float32 (or of the envs ``envs`` only): per drone position, velocity, roll/pitch/yaw, angular rate
        and vector to its target, scaled and clipped (:func:`~quad_envs.task_kernels.own_observation`), in the first
        15 of the D values a drone has in the observation space.
        """
        rows = self._all_envs if envs is None else np.asarray(envs, dtype=np.int64)
        out = np.empty((len(rows), self.n_drones, self.observation_space.shape[0] // self.n_drones), dtype=np.float32)
        own_observation(self.state, self.targets, self.alive, self._inverse_obs_scale, rows, out)
        return out

    def flat_observation(self, envs: np.ndarray | None = None) -> np.ndarray:
        """(E, observation size) float32 (or of the envs ``envs``): :meth:`observation`, each env's drones concatenated."""
        obs = self.observation(envs)
        return obs.reshape(len(obs), -1)

    # ------------------------------------------------------------------ episodes

    def _place(self, e: int, i: int, position: np.ndarray | None) -> None:
        """Drone i of env e at rest and level at ``position``, or parked (None)."""
        self.state[e, i] = PARKED_ROW
        if position is None:
            self.physics.park(e, i)
        else:
            self.state[e, i, 0:3] = position
            self.physics.place(e, i, position)

    def reset(self, envs: Sequence[int], rngs: Sequence[np.random.Generator], options: dict[str, Any] | None = None) -> None:
        """
        Start an episode in the envs ``envs``: new starts and targets (``options["starts"]`` / ``options["targets"]``,
        arrays of shape (N, 3) for every env or (E, N, 3), replace the drawn ones), the drones at rest and level at
        their starts, a new wind.

        :param rngs: the generator of each env in ``envs``
        """
        n = self.n_drones
        given = {}
        for key in ("starts", "targets"):
            if options is not None and options.get(key) is not None:
                value = np.asarray(options[key], dtype=float)
                if value.shape not in ((n, 3), (self.n_envs, n, 3)) or not np.all(np.isfinite(value)):
                    shapes = f"({n}, 3)" + (f" or ({self.n_envs}, {n}, 3)" if self.n_envs > 1 else "")
                    raise ValueError(f"options[{key!r}] must be {n} finite positions of shape {shapes}, got {value.shape}")
                given[key] = np.broadcast_to(value, (self.n_envs, n, 3))
        dynamics = self.dynamics
        for e, rng in zip(envs, rngs):
            self.starts[e], self.targets[e] = self.draw_starts_and_targets(rng)
            for key, value in given.items():
                getattr(self, key)[e] = value[e]
            if dynamics.join_window is not None:
                self.join_step[e] = dynamics.draw_join_steps(rng)
        envs = np.asarray(envs, dtype=np.int64)
        present = self.join_step == 0
        if dynamics.schedule is not None:
            present &= ~dynamics.schedule.out_of_service(self.clock)
        self.finished[envs], self.departed[envs], self.held[envs] = False, False, 0
        self.entered[envs] = present[envs]
        self.physics.place_fleets(envs, self.starts, present)
        reset_rows(
            envs,
            self.starts,
            self.targets,
            present,
            PARKED_ROW,
            self.state,
            self.alive,
            self.steps,
            self.distance,
            self.rotor_thrust,
            self.controller.reference,
        )
        self.wind.reset(envs, rngs)

    def reset_info(self) -> dict[str, Any]:
        """The info of a reset: as a step's with zero rewards and no events."""
        none = np.zeros((self.n_envs, self.n_drones), dtype=bool)
        return self.info(
            np.zeros((self.n_envs, self.n_drones), dtype=np.float32),
            {},
            none,
            none,
            np.zeros((self.n_envs, len(self.pair_rows)), dtype=bool),
        )

    def step(
        self, action: np.ndarray, rngs: Sequence[np.random.Generator]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """
        One control step of every env.

        :param action: (E, N d) joint actions
        :param rngs: one generator per env (the wind's draws)
        :return: reward vectors (E, N) float32, terminated (E,), truncated (E,) and the info arrays
        """
        E, n = self.n_envs, self.n_drones
        action = np.asarray(action)
        if action.dtype.kind != "f":
            action = action.astype(np.float64)
        if action.shape != (E, *self.action_space.shape):
            raise ValueError(
                f"action has shape {action.shape[1:] if E == 1 else action.shape}, expected "
                f"{self.action_space.shape if E == 1 else (E, *self.action_space.shape)}"
            )
        motor = self.action_model == "motor"
        commands = np.empty(action.shape)  # clipped, in float64; with rotor commands their thrusts
        total = clipped_commands(action, motor, self._half_max_thrust, commands)
        if not math.isfinite(total) and not np.isfinite(action).all():  # one sum: NaN and inf carry through it
            raise ValueError(
                "action contains NaN or inf: "
                f"{action.tolist() if action.size <= 64 else 'at ' + str(np.argwhere(~np.isfinite(action))[0])}"
            )
        previous_distance = self.distance

        wind = self.wind.step(1.0 / self.control_hz, rngs)
        if motor:
            self.rotor_thrust = commands.reshape(E, n, 4)
            self.physics.advance_motor(self.state, self.alive, self.rotor_thrust, wind, self.substeps)
        else:
            commands = commands.reshape(-1, 3)
            self.controller.plan(
                commands, 1.0 / self.control_hz, self.positions.reshape(-1, 3), self.velocities.reshape(-1, 3)
            )
            self.rotor_thrust = self.physics.advance_direction(self.state, self.alive, self.controller, wind, self.substeps)
        self.steps += 1
        self.clock += 1

        names, terms, rewards, pair_collided, collided, crashed, had_event, success = self._outcome(previous_distance)
        if self._changes:
            terminated = self._change_fleet(rngs, had_event, collided, success)
        elif self.collision_mode == "end":
            terminated = had_event
        else:
            terminated = ~self.alive.any(axis=1)
        truncated = self.steps >= self.max_episode_steps
        info = self.info(rewards, dict(zip(names, terms)), collided, crashed, pair_collided)
        info["is_success"] = success
        self._terms = names, terms
        return rewards, terminated, truncated, info

    def _outcome(self, previous_distance: np.ndarray) -> tuple:
        """
        What follows the physics in a step: its events (:meth:`events`, ``self.distance`` updated), rewards
        (:meth:`rewards`), with ``collision_mode="remove"`` the drones that collided or crashed taken out, and what
        they make of each episode (:func:`~quad_envs.task_kernels.step_outcome`).

        :return: the reward terms' names, the terms (T, E, N), the rewards (E, N) float32, the (E, P) pairs that
            collided, the (E, N) drones that collided and that crashed, and per env (E,) whether a drone collided or
            crashed and whether the episode is a success now
        """
        E = self.n_envs
        pair_distance, pair_collided, collided, crashed, tilt = self.events()
        events = dict(collided=collided, crashed=crashed, pair_distance=pair_distance, tilt=tilt)
        names, terms, rewards = self.rewards(previous_distance, events)
        if self.collision_mode == "remove":
            for e, i in np.argwhere(collided | crashed):
                self.alive[e, i] = False
                self.finished[e, i] = True
                self._place(e, i, None)
        had_event, success = np.empty(E, dtype=bool), np.empty(E, dtype=bool)
        step_outcome(self.alive, self.distance, collided, crashed, self.target_radius, had_event, success)
        return names, terms, rewards, pair_collided, collided, crashed, had_event, success

    def _change_fleet(self, rngs: Sequence[np.random.Generator], had_event, collided, success) -> np.ndarray:
        """
        After a step's events, the fleet's changes (:class:`~quad_envs.fleet_dynamics.FleetDynamics`): drones that
        have held their targets for ``hold_seconds`` leave for the episode (departed), drones out of service leave,
        drones whose join step has come and that are in service join (a drone that was present before in the
        episode comes back at a new start with a new target, :meth:`redraw_drone`; one whose start another drone
        is near starts elsewhere). No change in an env whose
        episode ended on an event. ``success`` (E,) is updated in place.

        :return: (E,) terminated: an event ended the episode (``collision_mode="end"``), or no drone is present
            and none will join before the time limit
        """
        E, n, dynamics = self.n_envs, self.n_drones, self.dynamics
        ended = had_event if self.collision_mode == "end" else np.zeros(E, dtype=bool)
        going_on = ~ended[:, None]
        changed = False
        if dynamics.hold_steps is not None:
            self.held = np.where(self.alive & (self.distance < self.target_radius), self.held + 1, 0)
            for e, i in np.argwhere((self.held >= dynamics.hold_steps) & going_on):
                self._leave(e, i)
                self.departed[e, i] = self.finished[e, i] = changed = True
        out = np.zeros(n, dtype=bool) if dynamics.schedule is None else dynamics.schedule.out_of_service(self.clock)
        if out.any():
            for e, i in np.argwhere(self.alive & out & going_on):
                self._leave(e, i)
                changed = True
        steps = self.steps[:, None]
        joining = ~self.alive & ~self.finished & (self.join_step <= steps) & ~out & going_on
        if joining.any():
            for e, i in np.argwhere(joining):
                if self.entered[e, i] or not self._start_is_clear(e, i):
                    start, target = self.redraw_drone(rngs[e], e, i)
                    self.starts[e, i] = start
                    if self.entered[e, i]:
                        self.targets[e, i] = target
                self.entered[e, i] = self.alive[e, i] = True
                self._place(e, i, self.starts[e, i])
            self.distance = self.target_distance()
            self.controller.reset(self.positions.reshape(-1, 3), joining.reshape(-1))
            changed = True
        if changed:  # success with the fleet as it is now; a drone that departed at its target counts as at it
            at_target = self.alive & (self.distance < self.target_radius)
            success[:] = (
                ~(self.alive & ~at_target).any(axis=1) & ~collided.any(axis=1) & (self.alive | self.departed).any(axis=1)
            )
        waiting = self.join_step > steps
        if out.any():  # out of service, back before the time limit
            back = dynamics.schedule.returns(self.clock) - self.clock
            waiting |= out & (back[None, :] <= self.max_episode_steps - steps)
        pending = ~self.alive & ~self.finished & waiting
        return ended | (~self.alive.any(axis=1) & ~pending.any(axis=1))

    def _start_is_clear(self, e: int, i: int) -> bool:
        """Whether drone i of env e can join at its start: at least ``spawn_separation`` from every drone present."""
        others = self.alive[e].copy()
        others[i] = False
        gaps = np.sqrt(((self.positions[e, others] - self.starts[e, i]) ** 2).sum(axis=1))
        return bool(np.all(gaps >= self.spawn_separation))

    def _leave(self, e: int, i: int) -> None:
        """Drone i of env e leaves the arena (parked, not alive)."""
        self.alive[e, i] = False
        self.held[e, i] = 0
        self._place(e, i, None)

    def redraw_drone(self, rng: np.random.Generator, e: int, i: int) -> tuple[np.ndarray, np.ndarray]:
        """The start and target of drone i of env e when it comes back after an absence: here its own again; a task
        may draw new ones (with ``rng``, env e's generator)."""
        return self.starts[e, i].copy(), self.targets[e, i].copy()

    def contacts(self) -> np.ndarray:
        """(E, P) the pairs the backend has in contact (Bullet's, ``collision_model`` "bullet" or "both"), both alive
        or not; all False with the sphere model."""
        if self.collision_model == "sphere":
            return self._no_contacts
        contacts = np.zeros_like(self._no_contacts)
        for e in range(self.n_envs):
            for pair in self.physics.contact_pairs(e):
                contacts[e, self._pair_index[pair]] = True
        return contacts

    def events(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        The step's events (:func:`~quad_envs.task_kernels.step_events`), ``self.distance`` updated: the (E, P) pair
        distances, the (E, P) pairs that collided (the sphere model and/or the backend's contacts, both drones
        alive) and the (E, N) drones in them, the (E, N) drones that crashed (on the ground, out of the arena,
        flipped, non-finite state) and the (E, N) tilts.
        """
        E, n, pairs = self.n_envs, self.n_drones, len(self.pair_rows)
        pair_distance, pair_collided = np.empty((E, pairs)), np.empty((E, pairs), dtype=bool)
        collided, crashed, tilt = np.empty((E, n), dtype=bool), np.empty((E, n), dtype=bool), np.empty((E, n))
        self.distance = np.empty((E, n))  # a new array: the step's info and previous_distance keep theirs
        spheres = self.collision_distance if self.collision_model in ("sphere", "both") else -np.inf
        step_events(
            self.state,
            self.targets,
            self.alive,
            self.pair_rows,
            self.pair_cols,
            spheres,
            self.contacts(),
            self.arena_half_width,
            self.arena_height,
            self.model.collision_radius + 0.02,
            self.distance,
            pair_distance,
            pair_collided,
            collided,
            crashed,
            tilt,
        )
        return pair_distance, pair_collided, collided, crashed, tilt

    def info(self, rewards, terms, collided, crashed, pair_collided) -> dict[str, Any]:
        """The step's info as arrays with an env axis (E, N, ...)."""
        events = {
            "reward_vector": np.asarray(rewards, dtype=np.float32),
            "collided": np.asarray(collided, dtype=bool),
            "pair_collided": pair_collided,
            "crashed": np.asarray(crashed, dtype=bool),
        }
        info = {**events, **self.state_info()}
        for name, value in terms.items():
            info[f"reward_{name}"] = value
        return info

    def state_info(self) -> dict[str, np.ndarray]:
        """
        The info's keys that describe the state (``alive``, ``distance_to_target``, ``at_target``, ``positions``,
        ``rotor_rpm``, ``wind``), new arrays with an env axis (:func:`~quad_envs.task_kernels.state_rows`).
        """
        E, n = self.n_envs, self.n_drones
        shapes = ((E, n, bool), (E, n, float), (E, n, bool), (E, n, 3, float), (E, n, 4, float), (E, n, 3, float))
        out = {key: np.empty(shape[:-1], dtype=shape[-1]) for key, shape in zip(STATE_KEYS, shapes)}
        self._write_state_rows(self._all_envs, out)
        return out

    def _write_state_rows(self, rows: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """The state's keys of the envs ``rows`` into those rows of the arrays ``out[key]``."""
        arrays = tuple(out[key] for key in STATE_KEYS)
        velocity, kf = self.wind.velocity, self.model.kf
        state_rows(rows, self.state, self.alive, self.distance, self.rotor_thrust, velocity, self.target_radius, kf, arrays)
        if self.dynamics.hold_steps is not None:  # a drone that departed at its target counts as at it
            out["at_target"][rows] |= self.departed[rows]

    def restarted_info(self, info: dict[str, Any], envs: np.ndarray) -> dict[str, Any]:
        """
        The info of a step (``info``, the last :meth:`step`'s) after the envs ``envs`` were reset, as Gymnasium's
        same-step autoreset gives it: their rows are their reset's (the state's keys anew, zero rewards, no events),
        the other rows the step's. New arrays: ``info`` stays as it is (the final info).
        """
        rows = np.asarray(envs, dtype=np.int64)
        out = {key: info[key].copy() for key in STATE_KEYS}
        self._write_state_rows(rows, out)
        names, terms = self._terms
        terms = terms.copy()  # one array for all the terms: cleared at once
        terms[:, rows] = 0.0
        out.update((f"reward_{name}", value) for name, value in zip(names, terms))
        for key, value in info.items():
            if key not in out:
                out[key] = value.copy()
                out[key][rows] = 0
        return out
