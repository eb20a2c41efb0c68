"""Callbacks for what the paper measures beyond SB3's own logs (per-agent returns, aggregated reward and
similarity are logged by :class:`~sb3_multicritic.MultiCriticPPO` itself)."""

from collections import deque

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback


class FleetMetricsCallback(BaseCallback):
    """
    Logs, over the last ``window`` episodes, ``rollout/collision_rate`` (the share of episodes with a collision)
    and ``rollout/at_target_rate`` (the share of drones at their target when the episode ended), from the
    ``info["collided"]`` and ``info["at_target"]`` of the quadcopter envs. SB3 logs ``rollout/success_rate``
    itself from ``info["is_success"]``.

    :param window: number of episodes averaged
    """

    def __init__(self, window: int = 100, verbose: int = 0):
        super().__init__(verbose)
        self.collisions: deque = deque(maxlen=window)
        self.at_target: deque = deque(maxlen=window)
        self._collided: np.ndarray | None = None

    def _on_training_start(self) -> None:
        self._collided = np.zeros(self.training_env.num_envs, dtype=bool)

    def _on_step(self) -> bool:
        assert self._collided is not None
        for idx, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"])):
            if "collided" in info:
                self._collided[idx] |= bool(np.any(info["collided"]))
            if done:
                self.collisions.append(self._collided[idx])
                self._collided[idx] = False
                if "at_target" in info:
                    self.at_target.append(float(np.mean(info["at_target"])))
        return True

    def _on_rollout_end(self) -> None:
        if self.collisions:
            self.logger.record("rollout/collision_rate", float(np.mean(self.collisions)))
        if self.at_target:
            self.logger.record("rollout/at_target_rate", float(np.mean(self.at_target)))
