"""Wind: none, constant, gusts and turbulence over an env axis, each env drawing from its own random generator."""

import math
from collections.abc import Sequence

import numpy as np

from quad_envs.jit import exact_jit

WIND_MODES = ("none", "constant", "gusts", "turbulence")
_BLOCK = 240  # control steps of random draws taken from an env's generator at once
_MAX_GUSTS = 8  # gusts blowing at once in one env (at 0.5 arrivals per second of 1 s each, more are very rare)


class WindModel:
    """
    The wind velocity at each drone of ``n_envs`` envs, updated once per control step.

    - ``"constant"``: one horizontal wind of speed ``strength`` and a random direction per episode;
    - ``"gusts"``: calm, with gusts (Poisson arrivals, 0.5 per second) that rise and fall over about a second
      to a peak of ``strength`` in a random horizontal direction (at most 8 at once: a ninth replaces the oldest);
    - ``"turbulence"``: an Ornstein-Uhlenbeck process per drone and axis (correlation time 0.5 s, standard
      deviation ``strength``, vertical at half the horizontal).

    Env e draws from its own generator ``rngs[e]`` only, in blocks of 240 control steps that run on across its
    episodes (a reset with another generator, i.e. a seeded one, starts a new block), so that its wind does not
    depend on the other envs nor on the order they are stepped in: the same seed gives the same wind in a
    one-env Bullet world and in env e of a batch.

    :param mode: one of :data:`WIND_MODES`
    :param strength: wind speed scale, m/s
    :param n_drones: drones per env
    :param n_envs: number of envs
    """

    def __init__(self, mode: str, strength: float, n_drones: int, n_envs: int = 1):
        if mode not in WIND_MODES:
            raise ValueError(f"Unknown wind {mode!r}: expected one of {WIND_MODES}")
        if not np.isfinite(strength) or strength < 0:
            raise ValueError(f"wind_strength must be a finite number >= 0, got {strength!r}")
        self.mode, self.strength, self.n_drones, self.n_envs = mode, float(strength), n_drones, n_envs
        self.velocity = np.zeros((n_envs, n_drones, 3))
        self.correlation_time = 0.5  # s, of the turbulence
        self._turbulence_scale = self.strength * np.array([1.0, 1.0, 0.5])
        self._gust_age = np.full((n_envs, _MAX_GUSTS), np.inf)  # s; inf: no gust in the slot
        self._gust_peak = np.zeros((n_envs, _MAX_GUSTS, 3))
        block = {"gusts": (_BLOCK, 2), "turbulence": (_BLOCK, n_drones, 3)}.get(mode)
        self._draws = None if block is None else np.zeros((n_envs, *block))
        self._next_draw = np.full(n_envs, _BLOCK)  # index of each env's next draw in its block
        self._spent = True  # some env's block is used up (its next draw at _BLOCK)
        self._sources: list[np.random.Generator | None] = [None] * n_envs  # the generator each block was drawn from
        self._envs = np.arange(n_envs)

    def reset(self, envs: Sequence[int], rngs: Sequence[np.random.Generator]) -> None:
        """Start an episode in the envs ``envs``: a new constant wind, no gusts, turbulence at rest."""
        envs = np.asarray(envs, dtype=int)
        self.velocity[envs] = 0.0
        self._gust_age[envs] = np.inf
        for e, rng in zip(envs, rngs):  # a new generator (a seeded reset) starts a new block; else the block goes on
            if rng is not self._sources[e]:
                self._sources[e], self._next_draw[e], self._spent = rng, _BLOCK, True
        if self.mode == "constant":
            for e, rng in zip(envs, rngs):
                angle = rng.uniform(0.0, 2.0 * np.pi)
                self.velocity[e] = self.strength * np.array([np.cos(angle), np.sin(angle), 0.0])

    def step(self, dt: float, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """
        Advance the wind of every env by ``dt``.

        :param rngs: one generator per env
        :return: the wind velocity at each drone, (E, N, 3), m/s
        """
        if self._draws is None:
            return self.velocity
        for e in np.flatnonzero(self._next_draw >= _BLOCK) if self._spent else ():
            if self.mode == "gusts":  # per step: an arrival test and a direction
                self._draws[e] = rngs[e].random((_BLOCK, 2))
            else:
                rngs[e].standard_normal(out=self._draws[e])  # in place: no block to allocate and copy
            self._next_draw[e] = 0
        if self.mode == "turbulence":
            decay = math.exp(-dt / self.correlation_time)
            scale = self._turbulence_scale * math.sqrt(1.0 - decay * decay)
            self._spent = _turbulence_step(self.velocity, self._draws, self._next_draw, decay, scale, _BLOCK)
            return self.velocity
        draw = self._draws[self._envs, self._next_draw]
        self._next_draw += 1
        self._spent = bool(self._next_draw.max() >= _BLOCK)
        if self.mode == "gusts":
            arrives = np.flatnonzero(draw[:, 0] < 0.5 * dt)
            if len(arrives):
                slot = np.argmax(self._gust_age[arrives], axis=1)  # a free slot (inf), else the oldest gust
                angle = 2.0 * np.pi * draw[arrives, 1]
                self._gust_age[arrives, slot] = 0.0
                self._gust_peak[arrives, slot] = self.strength * np.stack(
                    [np.cos(angle), np.sin(angle), np.zeros_like(angle)], 1
                )
            self._gust_age += dt
            self._gust_age[self._gust_age >= 1.0] = np.inf
            blowing = np.isfinite(self._gust_age)
            weight = np.where(blowing, np.sin(np.pi * np.where(blowing, self._gust_age, 0.0)), 0.0)
            self.velocity[:] = np.einsum("eg,egk->ek", weight, self._gust_peak)[:, None, :]
        return self.velocity


@exact_jit
def _turbulence_step(velocity, draws, next_draw, decay, scale, block):
    """
    The turbulence's step in every env: ``velocity = decay velocity + scale draw``, each env's next draw of its block.

    :return: whether some env has used up its block (its next draw at ``block``)
    """
    n_envs, n_drones = velocity.shape[0], velocity.shape[1]
    spent = False
    for e in range(n_envs):
        draw = draws[e, next_draw[e]]
        for i in range(n_drones):
            for k in range(3):
                velocity[e, i, k] = velocity[e, i, k] * decay + draw[i, k] * scale[k]
        next_draw[e] += 1
        spent = spent or next_draw[e] >= block
    return spent
