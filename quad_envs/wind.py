"""Wind: none, constant, gusts and turbulence, drawn from the env's own random generator."""

import numpy as np

WIND_MODES = ("none", "constant", "gusts", "turbulence")


class WindModel:
    """
    The wind velocity at each drone, updated once per control step.

    - ``"constant"``: one horizontal wind of speed ``strength`` and a random direction per episode;
    - ``"gusts"``: calm, with gusts (Poisson arrivals, 0.5 per second) that rise and fall over about a second
      to a peak of ``strength`` in a random horizontal direction;
    - ``"turbulence"``: an Ornstein-Uhlenbeck process per drone and axis (correlation time 0.5 s, standard
      deviation ``strength``, vertical at half the horizontal).

    :param mode: one of :data:`WIND_MODES`
    :param strength: wind speed scale, m/s
    :param n_drones: number of drones
    """

    def __init__(self, mode: str, strength: float, n_drones: int):
        if mode not in WIND_MODES:
            raise ValueError(f"Unknown wind {mode!r}: expected one of {WIND_MODES}")
        if not np.isfinite(strength) or strength < 0:
            raise ValueError(f"wind_strength must be a finite number >= 0, got {strength!r}")
        self.mode, self.strength, self.n_drones = mode, float(strength), n_drones
        self.velocity = np.zeros((n_drones, 3))
        self._gusts: list[tuple[float, np.ndarray]] = []  # (age in s, peak velocity)
        self.correlation_time = 0.5  # s, of the turbulence
        self._turbulence_scale = self.strength * np.array([1.0, 1.0, 0.5])

    @property
    def active(self) -> bool:
        """Whether any wind blows in this mode."""
        return self.mode != "none" and self.strength > 0

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode: a new constant wind, no gusts, turbulence at rest."""
        self.velocity = np.zeros((self.n_drones, 3))
        self._gusts = []
        if self.mode == "constant":
            angle = rng.uniform(0.0, 2.0 * np.pi)
            self.velocity[:] = self.strength * np.array([np.cos(angle), np.sin(angle), 0.0])

    def step(self, dt: float, rng: np.random.Generator) -> np.ndarray:
        """
        Advance the wind by ``dt``.

        :return: the wind velocity at each drone, (n, 3), m/s
        """
        if self.mode == "gusts":
            if rng.random() < 0.5 * dt:
                angle = rng.uniform(0.0, 2.0 * np.pi)
                self._gusts.append((0.0, self.strength * np.array([np.cos(angle), np.sin(angle), 0.0])))
            self._gusts = [(age + dt, peak) for age, peak in self._gusts if age + dt < 1.0]
            total = sum((np.sin(np.pi * age) * peak for age, peak in self._gusts), np.zeros(3))
            self.velocity[:] = total
        elif self.mode == "turbulence":
            decay = np.exp(-dt / self.correlation_time)
            noise = rng.standard_normal((self.n_drones, 3)) * (self._turbulence_scale * np.sqrt(1.0 - decay * decay))
            self.velocity = decay * self.velocity + noise
        return self.velocity
