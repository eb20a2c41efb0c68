"""Hover with rotor balancing on 4-D motor control."""

from typing import Any

import numpy as np

from quad_envs.fleet_env import QuadFleetEnv
from quad_envs.fleet_task import FleetTask


class HoverTask(FleetTask):
    """The hover task over arrays with an env axis: see :class:`QuadHoverEnv` for its description."""

    def __init__(self, n_envs: int, physics: Any, n_drones: int = 1, action_model: str = "motor", **kwargs: Any):
        super().__init__(n_envs, physics, n_drones=n_drones, action_model=action_model, **kwargs)

    def draw_starts_and_targets(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        spacing = 2.0 * self.safety_radius + 0.3
        x = (np.arange(self.n_drones) - (self.n_drones - 1) / 2.0) * spacing
        targets = np.stack([x, np.zeros(self.n_drones), np.ones(self.n_drones)], axis=1)
        offset = rng.uniform(-1.0, 1.0, (self.n_drones, 3))
        offset *= 0.1 * rng.uniform(0.0, 1.0, (self.n_drones, 1)) / np.linalg.norm(offset, axis=1, keepdims=True)
        return targets + offset, targets

    def reward_terms(self, previous_distance: np.ndarray, events: dict[str, np.ndarray]) -> dict[str, Any]:
        rpm = self.model.rpm(self.rotor_thrust)
        return {
            "alive": np.ones((self.n_envs, self.n_drones)),
            "position": -2.0 * self.distance,
            "attitude": -0.5 * events["tilt"],
            "balance": -0.5 * rpm.std(axis=-1) / self.model.hover_rpm,
            "crash": -10.0 * (events["crashed"] | events["collided"]),
        }


class QuadHoverEnv(QuadFleetEnv):
    """
    ## Description
    Each of ``n_drones`` quadrotors (1 by default) must hold its hover point, 1 m above the ground, from a
    start up to 0.1 m away from it, with level attitude and balanced rotors, by commanding its four rotors.

    ## Action Space
    ``Box(-1, 1, (4 n_drones,))`` with the default ``action_model="motor"``: rotor commands, -1 off, +1 full
    thrust, linear in thrust (hover at ``2 / 2.25 - 1``). ``"direction"`` works too (3 per drone).

    ## Observation Space
    As :class:`quad_envs.MultiQuadNavEnv`: 15 normalized values per drone, the target being the hover point.

    ## Rewards
    Per drone: ``alive`` +1, ``position`` -2 x the distance to the hover point, ``attitude`` -0.5 tilt,
    ``balance`` -0.5 x the standard deviation of the four rotor speeds over the hover speed, ``crash`` -10.

    ## Episode End
    Terminated on a crash (ground, out of the arena, flipped) or a collision, truncated after
    ``episode_seconds``.

    ## Arguments
    As :class:`quad_envs.MultiQuadNavEnv`, with ``action_model="motor"`` by default.

    ## Version History
    * v0: initial version
    """

    task_class = HoverTask
