"""The navigation task over arrays with an env axis (:class:`NavigationTask`), the one implementation that the Bullet
env (:class:`~quad_envs.navigation.MultiQuadNavEnv`) and the batched env run; its start and target draws."""

from typing import Any

import numpy as np
from gymnasium import spaces

from quad_envs.fleet_task import OBS_PER_DRONE, FleetTask
from quad_envs.scripted import potential_field_actions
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


def draw_clear_of(
    rng: np.random.Generator, low: np.ndarray, high: np.ndarray, separation: float, others: np.ndarray
) -> np.ndarray:
    """
    One point uniform in the box [low, high] at least ``separation`` from each of ``others`` (K, 3): the first of up
    to 200 candidates ``rng.uniform(low, high)`` that is, else the candidate farthest from them.
    """
    best, best_gap = None, -np.inf
    for _ in range(_ATTEMPTS):
        point = rng.uniform(low, high)
        gap = np.sqrt(((others - point) ** 2).sum(axis=1)).min() if len(others) else np.inf
        if gap >= separation:
            return point
        if gap > best_gap:
            best, best_gap = point, gap
    return best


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
        self.spawn_separation = self.collision_distance + self.proximity_margin + 0.1  # as the starts are drawn
        margin, reach = 0.3, self.arena_half_width
        #: The box starts and targets are drawn in: 0.3 m inside the arena's walls, 0.5 to 1.5 m high.
        self._start_box = (
            np.array([-reach + margin, -reach + margin, 0.5]),
            np.array([reach - margin, reach - margin, min(1.5, self.arena_height - margin)]),
        )

    def draw_starts_and_targets(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        low, high = self._start_box
        starts, targets = draw_separated(rng, self.n_drones, low, high, self.spawn_separation, sets=2)
        if self.swap_probability > 0 and rng.random() < self.swap_probability:
            targets = low + high - starts  # the starts mirrored through the centre of the box
        return starts, targets

    def redraw_drone(self, rng: np.random.Generator, e: int, i: int) -> tuple[np.ndarray, np.ndarray]:
        """A new start clear of the drones present and a new target clear of the others' (a drone back after an
        absence takes both, one whose start is taken the start)."""
        low, high = self._start_box
        others = np.arange(self.n_drones) != i
        start = draw_clear_of(rng, low, high, self.spawn_separation, self.positions[e, others & self.alive[e]])
        return start, draw_clear_of(rng, low, high, self.spawn_separation, self.targets[e, others])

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
