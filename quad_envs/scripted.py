"""The scripted navigation fleet: a potential field toward each drone's target and away from its neighbours."""

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from quad_envs.navigation import MultiQuadNavEnv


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

    def __init__(self, env: "MultiQuadNavEnv", gain: float = 3.0, radius: float = 0.8, slow_radius: float = 1.0 / 3.0):
        from quad_envs.navigation import MultiQuadNavEnv  # (the env's module imports the task, which imports this one)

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
