"""
Fleets that change during the episode: the settings of drones that join, leave at their targets and go out of
service (:class:`FleetDynamics`), and the service schedule that every env of a vector env shares
(:class:`ServiceSchedule`).
"""

from collections.abc import Sequence
from typing import Any

import numpy as np


def _window(name: str, value: Any, low: float) -> tuple[float, float] | None:
    """``value`` as a (lo, hi) window of seconds with ``low`` <= lo <= hi, or None.

    :raises ValueError: naming ``name`` when it is not two finite numbers in order
    """
    if value is None:
        return None
    window = np.asarray(value, dtype=float) if np.ndim(value) == 1 else None
    if window is None or window.shape != (2,) or not np.all(np.isfinite(window)) or window[0] < low or window[0] > window[1]:
        bound = "0 <=" if low == 0 else "0 <"
        raise ValueError(f"{name} must be two numbers of seconds (lo, hi) with {bound} lo <= hi, got {value!r}")
    if low > 0 and window[0] <= 0:
        raise ValueError(f"{name} must be two numbers of seconds (lo, hi) with 0 < lo <= hi, got {value!r}")
    return float(window[0]), float(window[1])


class ServiceSchedule:
    """
    When each dynamic drone is out of service, in control steps of the env's clock (steps since the env was made,
    across episodes): in service for a time uniform in ``service_steps``, then out for a time uniform in
    ``absence_steps``, and again; the first period in service lasts uniform in [0, ``service_steps[1]``] (a random
    phase). Drone i's periods are drawn from ``numpy.random.default_rng([seed, i])``, so every env made with the
    same ``seed`` (the envs of a vector env, Bullet or batched) has the same schedule and its drones' critics can sit
    idle for whole rollouts. Drawn as the clock reaches them.

    :param dynamic: (N,) which drones have a schedule (the others are always in service)
    :param service_steps: (lo, hi) control steps in service between two absences
    :param absence_steps: (lo, hi) control steps of one absence
    :param seed: the schedule's seed
    """

    def __init__(self, dynamic: np.ndarray, service_steps: tuple[int, int], absence_steps: tuple[int, int], seed: int):
        self.dynamic = np.asarray(dynamic, dtype=bool)
        self.service_steps, self.absence_steps = service_steps, absence_steps
        self._rngs = {int(i): np.random.default_rng([int(seed), int(i)]) for i in np.flatnonzero(self.dynamic)}
        # per drone the clock values at which it goes out and comes back, alternately: out during [b0, b1), [b2, b3)
        self._bounds = {i: [int(rng.integers(0, service_steps[1] + 1))] for i, rng in self._rngs.items()}

    def _extend(self, i: int, clock: int) -> list[int]:
        bounds, rng = self._bounds[i], self._rngs[i]
        while bounds[-1] <= clock:
            low, high = self.absence_steps if len(bounds) % 2 == 1 else self.service_steps
            bounds.append(bounds[-1] + int(rng.integers(low, high + 1)))
        return bounds

    def out_of_service(self, clock: int) -> np.ndarray:
        """(N,) which drones are out of service at ``clock``."""
        out = np.zeros(len(self.dynamic), dtype=bool)
        for i in self._rngs:
            bounds = self._extend(i, clock)
            out[i] = int(np.searchsorted(bounds, clock, side="right")) % 2 == 1
        return out

    def returns(self, clock: int) -> np.ndarray:
        """(N,) the clock at which each drone is next in service (``clock`` for a drone in service now)."""
        back = np.full(len(self.dynamic), clock, dtype=np.int64)
        for i in self._rngs:
            bounds = self._extend(i, clock)
            k = int(np.searchsorted(bounds, clock, side="right"))
            if k % 2 == 1:
                back[i] = bounds[k]
        return back


def fleet_changes(env_kwargs: dict[str, Any]) -> bool:
    """
    Whether ``MultiQuadNav-v0`` with ``env_kwargs`` has a fleet that changes during the episode: drones that join
    late (``join_window``, or a ``join_steps`` above 0), leave at their targets (``hold_seconds``) or go out of
    service (``absence_seconds``). Without them only collisions (``collision_mode="remove"``) remove drones.
    """
    join_steps = env_kwargs.get("join_steps")
    return any(env_kwargs.get(key) is not None for key in ("join_window", "hold_seconds", "absence_seconds")) or bool(
        join_steps is not None and np.any(np.asarray(join_steps) > 0)
    )


class FleetDynamics:
    """
    The settings of a fleet that changes during the episode, checked, in control steps (see
    :class:`quad_envs.MultiQuadNavEnv`, "Fleets that change"). ``active`` is False when none is set: today's fixed
    fleet (``join_steps`` aside).

    :param n_drones: the fleet's size
    :param control_hz: control steps per second
    :param join_window: (lo, hi) seconds: drones ``fixed_drones`` .. n - 1 join at a time drawn per episode in it
    :param fixed_drones: the first drones, present from the start and always in service
    :param hold_seconds: a drone that has been at its target this long leaves the arena (counts as at target)
    :param absence_seconds: (lo, hi) seconds of one absence of a dynamic drone (:class:`ServiceSchedule`)
    :param service_seconds: (lo, hi) seconds in service between two absences
    :param absence_seed: the service schedule's seed, shared by the envs of a vector env
    """

    def __init__(
        self,
        n_drones: int,
        control_hz: int,
        join_window: Sequence[float] | None = None,
        fixed_drones: int = 1,
        hold_seconds: float | None = None,
        absence_seconds: Sequence[float] | None = None,
        service_seconds: Sequence[float] = (8.0, 24.0),
        absence_seed: int = 0,
    ):
        if isinstance(fixed_drones, (bool, np.bool_)) or not isinstance(fixed_drones, (int, np.integer)):
            raise ValueError(f"fixed_drones must be an integer in [1, n_drones={n_drones}], got {fixed_drones!r}")
        if not 1 <= fixed_drones <= n_drones:
            raise ValueError(f"fixed_drones must be an integer in [1, n_drones={n_drones}], got {fixed_drones!r}")
        if hold_seconds is not None and (not np.isfinite(hold_seconds) or hold_seconds <= 0):
            raise ValueError(f"hold_seconds must be a finite number > 0 (or None: drones stay), got {hold_seconds!r}")
        if isinstance(absence_seed, (bool, np.bool_)) or not isinstance(absence_seed, (int, np.integer)) or absence_seed < 0:
            raise ValueError(f"absence_seed must be an integer >= 0, got {absence_seed!r}")
        join = _window("join_window", join_window, 0.0)
        absence = _window("absence_seconds", absence_seconds, 1e-9)
        service = _window("service_seconds", service_seconds, 1e-9)

        def steps(seconds: float) -> int:
            return max(1, int(round(seconds * control_hz)))

        self.n_drones, self.fixed_drones = int(n_drones), int(fixed_drones)
        self.dynamic = np.arange(n_drones) >= fixed_drones  # the drones that join late and go out of service
        self.join_window = None if join is None else (int(round(join[0] * control_hz)), int(round(join[1] * control_hz)))
        self.hold_steps = None if hold_seconds is None else steps(hold_seconds)
        self.schedule = (
            None
            if absence is None
            else ServiceSchedule(
                self.dynamic, (steps(service[0]), steps(service[1])), (steps(absence[0]), steps(absence[1])), absence_seed
            )
        )
        self.active = bool(join is not None or hold_seconds is not None or absence is not None)

    def draw_join_steps(self, rng: np.random.Generator) -> np.ndarray:
        """(N,) one episode's join steps: 0 for the fixed drones, uniform in the join window for the others."""
        join = np.zeros(self.n_drones, dtype=np.int64)
        if self.join_window is not None:
            low, high = self.join_window
            join[self.dynamic] = rng.integers(low, high + 1, size=int(self.dynamic.sum()))
        return join
