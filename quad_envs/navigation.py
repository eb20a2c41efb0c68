"""Target navigation with collision avoidance for a fleet of quadcopters."""

from typing import Any

import numpy as np
from gymnasium import spaces

from quad_envs.fleet_env import QuadFleetEnv
from quad_envs.fleet_task import OBS_PER_DRONE, FleetTask
from quad_envs.task_kernels import NAVIGATION_TERMS, navigation_rewards, neighbor_observation, separated_points

NEIGHBOR_RANGE = 1.0  # m: the scale of a neighbour's relative position (clipped: further reads as 1 m)
NEIGHBOR_SPEED = 2.0  # m/s: the scale of a neighbour's relative velocity
_ATTEMPTS = 200  # candidates per point before a start or target draw gives up


def draw_separated(
    rng: np.random.Generator, n: int, low: np.ndarray, high: np.ndarray, separation: float, sets: int = 1
) -> np.ndarray:
    """
    ``n`` points uniform in the box [low, high] and at least ``separation`` apart (rejection sampling: up to 200
    candidates per point, :func:`~quad_envs.task_kernels.separated_points`), ``sets`` times one after the other.
    The points and the generator's state afterwards are those of drawing one candidate at a time with
    ``rng.uniform(low, high)``: a block of draws is taken at once, then the generator is set back and takes just
    the draws used.

    :return: (n, 3), or (sets, n, 3) when ``sets`` > 1
    :raises ValueError: when the box cannot hold ``n`` points that far apart
    """
    points = np.empty((sets, n, 3))
    low, high, bit_generator = np.asarray(low, dtype=float), np.asarray(high, dtype=float), rng.bit_generator
    size, most = 3 * sets * (n + 8), 3 * sets * n * _ATTEMPTS
    while True:
        saved = bit_generator.state
        used = separated_points(rng.random(size), n, low, high, float(separation), _ATTEMPTS, points)
        if used == -2:
            raise ValueError(
                f"Cannot place {n} drones at least {separation:.2f} m apart in the box {low.tolist()}..{high.tolist()}: "
                "enlarge arena_half_width or lower safety_radius"
            )
        bit_generator.state = saved
        if used >= 0:
            rng.random(used)
            return points if sets > 1 else points[0]
        size = min(4 * size, most)  # the block ran out: again from the same state with a larger one


class NavigationTask(FleetTask):
    """The navigation task over arrays with an env axis: see :class:`MultiQuadNavEnv` for its description."""

    def __init__(
        self,
        n_envs: int,
        physics: Any,
        proximity_margin: float = 0.2,
        proximity_penalty: float = 1.0,
        proximity_horizon: float = 0.0,
        collision_penalty: float = 10.0,
        observe_neighbors: int = 0,
        swap_probability: float = 0.0,
        collision_margin: float = 0.0,
        **kwargs: Any,
    ):
        if (
            isinstance(observe_neighbors, (bool, np.bool_))
            or not isinstance(observe_neighbors, (int, np.integer))
            or observe_neighbors < 0
        ):
            raise ValueError(f"observe_neighbors must be an integer >= 0, got {observe_neighbors!r}")
        for name, value in (
            ("proximity_margin", proximity_margin),
            ("proximity_penalty", proximity_penalty),
            ("proximity_horizon", proximity_horizon),
            ("collision_penalty", collision_penalty),
            ("collision_margin", collision_margin),
        ):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not 0.0 <= swap_probability <= 1.0:
            raise ValueError(f"swap_probability must be a probability in [0, 1], got {swap_probability!r}")
        if proximity_penalty > 0 and proximity_margin == 0:
            raise ValueError("proximity_margin must be > 0 when proximity_penalty > 0 (the width of the proximity zone, m)")
        super().__init__(n_envs, physics, **kwargs)
        self.observe_neighbors = int(observe_neighbors)
        per_drone = OBS_PER_DRONE + 6 * self.observe_neighbors
        self.observation_space = spaces.Box(-1.0, 1.0, (self.n_drones * per_drone,), dtype=np.float32)
        self.swap_probability = float(swap_probability)
        self.proximity_margin, self.proximity_penalty = float(proximity_margin), float(proximity_penalty)
        self.proximity_horizon = float(proximity_horizon)
        self.collision_penalty = float(collision_penalty)
        self.collision_margin = float(collision_margin)
        self.collision_distance += self.collision_margin
        margin, reach = 0.3, self.arena_half_width
        #: The box starts and targets are drawn in: 0.3 m inside the arena's walls, 0.5 to 1.5 m high.
        self._start_box = (
            np.array([-reach + margin, -reach + margin, 0.5]),
            np.array([reach - margin, reach - margin, min(1.5, self.arena_height - margin)]),
        )

    def draw_starts_and_targets(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        low, high = self._start_box
        separation = self.collision_distance + self.proximity_margin + 0.1
        starts, targets = draw_separated(rng, self.n_drones, low, high, separation, sets=2)
        if self.swap_probability > 0 and rng.random() < self.swap_probability:
            targets = low + high - starts  # the starts mirrored through the centre of the box
        return starts, targets

    def rewards(
        self, previous_distance: np.ndarray, events: dict[str, np.ndarray]
    ) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """The reward terms and their sums, at once (:func:`~quad_envs.task_kernels.navigation_rewards`)."""
        terms, rewards = (
            np.empty((len(NAVIGATION_TERMS), self.n_envs, self.n_drones)),
            np.empty((self.n_envs, self.n_drones), np.float32),
        )
        navigation_rewards(
            self.state,
            self.alive,
            previous_distance,
            self.distance,
            self.pair_rows,
            self.pair_cols,
            events["pair_distance"],
            events["collided"],
            events["crashed"],
            events["tilt"],
            self.target_radius,
            self.collision_distance,
            self.proximity_margin,
            self.proximity_penalty,
            self.proximity_horizon,
            self.collision_penalty,
            terms,
            rewards,
        )
        return NAVIGATION_TERMS, terms, rewards

    def observation(self, envs: np.ndarray | None = None) -> np.ndarray:
        """(E, N, 15 + 6 k): the own state and the relative positions and velocities of the k nearest drones."""
        out = super().observation(envs)
        if self.observe_neighbors > 0:
            rows = self._all_envs if envs is None else np.asarray(envs, dtype=np.int64)
            neighbor_observation(self.state, self.alive, self.observe_neighbors, NEIGHBOR_RANGE, NEIGHBOR_SPEED, rows, out)
        return out

    def scripted_actions(self) -> np.ndarray:
        """(E, N 3) the actions :class:`PotentialFieldPolicy` (default settings) takes in every env."""
        if self.action_model != "direction":
            raise ValueError(
                f"the scripted fleet flies direction commands: it needs action_model='direction', got {self.action_model!r}"
            )
        return potential_field_actions(self.positions, self.targets, self.alive).reshape(self.n_envs, -1)


class MultiQuadNavEnv(QuadFleetEnv):
    """
    ## Description
    ``n_drones`` Crazyflie-class quadrotors (PyBullet, 240 Hz physics) must each fly to their own target
    without colliding. The collision distance d is ``2 safety_radius + collision_margin`` between centres
    (``collision_margin`` 0 by default: a margin for training only, so that the drones learn to keep clear of the
    task's own distance). Starts and targets are drawn per episode, at least ``d + proximity_margin + 0.1`` m
    apart (so that drones hovering at their targets are clear of each other's proximity zone). With
    probability ``swap_probability`` an episode's targets are the starts mirrored through the centre of the arena
    instead (every path passes the middle): a training distribution with more encounters.
    One joint action controls the fleet; each drone's reward is its own (the reward vector).

    ## Action Space
    ``Box(-1, 1, (n_drones * d,))``, drone i's slice is ``[i d, (i + 1) d)``.
    ``action_model="direction"`` (d = 3): a velocity command (times ``max_speed`` m/s) tracked by the onboard
    controller; zero holds position. ``"motor"`` (d = 4): rotor commands, -1 off, +1 full thrust.

    ## Observation Space
    ``Box(-1, 1, (15 n_drones,), float32)``: per drone its position, velocity, roll/pitch/yaw, angular rate and
    the vector to its target, each normalized by the arena size or a fixed scale and clipped. Removed or
    not-yet-joined drones have zero slots. With ``observe_neighbors=k`` each drone's slot also holds the relative
    positions (per axis, over 1 m) and velocities (over 2 m/s) of its ``k`` nearest other drones, nearest first
    (``(15 + 6 k) n_drones`` values; an absent neighbour, removed or beyond the other ``n_drones - 1``, reads as
    far away and at rest, so one ``k`` serves every fleet size).

    ## Rewards
    Per drone (each term also in ``info["reward_<term>"]``): ``progress`` 10 x the decrease of the distance to
    its target; ``target`` +1 per step within ``target_radius`` (0.15 m); ``proximity`` -``proximity_penalty``
    x the sum over the other drones of how far each has entered the drone's proximity zone (1 at the collision
    distance d, 0 at ``d + proximity_margin``), measured at the pair's closest
    approach within the next ``proximity_horizon`` seconds if both kept their velocities (0: the current
    distance); ``collision`` -``collision_penalty``
    (10); ``crash`` -10;
    ``attitude`` -0.1 tilt^2. The scalar reward is the sum over drones; the vector is ``info["reward_vector"]``.

    ## Episode End
    Terminated on a collision (sphere model: two drones closer than d; and/or Bullet
    contacts) or a crash (ground, out of the arena, flipped, non-finite state). With
    ``collision_mode="remove"`` the drones involved are removed instead (``info["alive"]``) and the episode
    terminates when none is left. Truncated after ``episode_seconds``. ``info["is_success"]`` at the end: every
    remaining drone at its target and no collision.

    ## Arguments
    ``n_drones`` (>= 1), ``action_model`` ("direction" | "motor"), ``physics_hz`` (240) and ``control_hz`` (30,
    a divisor of ``physics_hz``), ``episode_seconds`` (8), ``wind`` ("none" | "constant" | "gusts" |
    "turbulence") and ``wind_strength`` (m/s), ``drag_coefficient`` (kg/s, airspeed drag), ``collision_mode``
    ("end" | "remove"), ``collision_model`` ("sphere" | "bullet" | "both"), ``safety_radius`` (m),
    ``swap_probability`` (0), ``collision_margin`` (m, 0), ``proximity_margin`` (m, 0.2), ``proximity_penalty``
    (1.0; 0 turns the term off) and ``proximity_horizon`` (s, 0), ``collision_penalty`` (10, per drone in a
    collision), ``observe_neighbors``
    (0, any k >= 0), ``join_steps`` (per drone, the step it joins at; 0 = from the start),
    ``arena_half_width`` (m, default 1 + 0.25 sqrt(n)), ``arena_height`` (m), ``max_speed`` (m/s),
    ``render_mode``, ``render_size``.

    ## Version History
    * v0: initial version
    """

    task_class = NavigationTask
    #: The arguments that shape training only (episodes that go on past a collision, more head-on encounters, a
    #: margin on the collision distance): an evaluation sets them to these values, so that it measures the task.
    evaluation_kwargs = dict(collision_mode="end", swap_probability=0.0, collision_margin=0.0)

    def scripted_action(self) -> np.ndarray:
        """
        The action :class:`PotentialFieldPolicy` (default settings) takes in the current state: the expert of
        :class:`~sb3_multicritic.common.callbacks.BehaviorCloningCallback`, reachable through ``VecEnv.env_method``.
        """
        return self.task.scripted_actions()[0].astype(np.float32)


def potential_field_actions(
    positions: np.ndarray,
    targets: np.ndarray,
    alive: np.ndarray,
    gain: float = 3.0,
    radius: float = 0.8,
    slow_radius: float = 1.0 / 3.0,
) -> np.ndarray:
    """
    The direction commands of :class:`PotentialFieldPolicy` for arrays of envs.

    :param positions: (E, N, 3)
    :param targets: (E, N, 3)
    :param alive: (E, N)
    :return: (E, N, 3) float32 commands in [-1, 1]
    """
    to_target = targets - positions
    distance = np.linalg.norm(to_target, axis=-1, keepdims=True)
    command = to_target / np.maximum(distance, 1e-9) * np.minimum(1.0, distance / slow_radius)
    separation = positions[:, :, None] - positions[:, None]  # (e, i, j): from drone j to drone i
    gap = np.linalg.norm(separation, axis=-1)
    near = (gap < radius) & alive[:, None, :] & ~np.eye(positions.shape[1], dtype=bool)
    push = np.where(near, gain * (1.0 - gap / radius) / np.maximum(gap, 1e-9), 0.0)
    command = command + (push[..., None] * separation).sum(axis=2)
    return np.clip(command, -1.0, 1.0).astype(np.float32)


class PotentialFieldPolicy:
    """
    A scripted fleet for :class:`MultiQuadNavEnv` with ``action_model="direction"``: each drone flies at full speed
    toward its target (slowing within ``slow_radius`` of it) and is pushed away from every other drone nearer than
    ``radius``, by ``gain`` x (1 - distance / radius) along their separation. A reference for the learned
    policies: ``predict`` has SB3's signature (it reads the env's state, not the observation), so
    :func:`sb3_multicritic.evaluation.evaluate` plays it like a model.

    :param env: the (unwrapped) navigation env it controls
    :param gain: strength of the push, in units of the full speed command
    :param radius: distance (m, between centres) below which two drones push each other apart
    :param slow_radius: distance (m) to the target below which the drone slows down proportionally
    """

    def __init__(self, env: MultiQuadNavEnv, gain: float = 3.0, radius: float = 0.8, slow_radius: float = 1.0 / 3.0):
        if not isinstance(env, MultiQuadNavEnv) or env.action_model != "direction":
            raise ValueError(f"PotentialFieldPolicy needs a MultiQuadNavEnv with action_model='direction', got {env!r}")
        self.env, self.gain, self.radius, self.slow_radius = env, float(gain), float(radius), float(slow_radius)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        env = self.env
        command = potential_field_actions(
            env.positions[None], env.targets[None], env.alive[None], self.gain, self.radius, self.slow_radius
        )
        return command.reshape(env.action_space.shape), None
