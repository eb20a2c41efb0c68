"""ArmEnv: a PyBullet robot arm that follows a choreography of conflicting sub-targets (multi-objective)."""

from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p
import pybullet_data
from gymnasium import spaces
from gymnasium.utils import EzPickle

from quad_envs.checks import check_choice, check_rates
from quad_envs.rendering import camera_frame

# Tracked links of the KUKA iiwa and the joints each objective commands (its exclusive action slice).
OBJECTIVES = (
    dict(name="elbow", link=3, joints=(0, 1, 2)),
    dict(name="wrist", link=5, joints=(3, 4)),
    dict(name="hand", link=6, joints=(5, 6)),
)
HOME = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


class ArmEnv(gym.Env, EzPickle):
    """
    ## Description
    A 7-joint KUKA iiwa arm (PyBullet, fixed base) must follow a choreography: each of three links (elbow,
    wrist, hand) has its own target that moves along its own closed path during the episode. The links are
    coupled through the arm, so the sub-targets conflict; each objective commands its own joints.

    ## Action Space
    ``Box(-1, 1, (7,))``: joint velocity commands (times ``max_joint_speed`` rad/s), split by objective:
    elbow joints 0-2, wrist joints 3-4, hand joints 5-6 (``action_groups = [3, 2, 2]``).

    ## Observation Space
    ``Box(-1, 1, (25,), float32)``: joint angles over their limits, joint speeds over ``max_joint_speed``,
    the vector from each tracked link to its target (over 1 m), and the choreography's phase (sin, cos).

    ## Rewards
    One component per objective: ``-distance(link, target)`` in m. The scalar reward is their sum; the
    vector is ``info["reward_vector"]`` and declared by ``reward_space``.

    ## Episode End
    Truncated after ``episode_seconds``; there is no terminal state.

    ## Arguments
    ``physics_hz`` (240) and ``control_hz`` (30, a divisor of ``physics_hz``), ``episode_seconds`` (8),
    ``period`` (s, of the choreography), ``radius`` (m, of the target paths), ``max_joint_speed`` (rad/s).

    ## Version History
    * v0: initial version
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        physics_hz: int = 240,
        control_hz: int = 30,
        episode_seconds: float = 8.0,
        period: float = 4.0,
        radius: float = 0.12,
        max_joint_speed: float = 1.5,
        render_mode: str | None = None,
    ):
        EzPickle.__init__(
            self,
            physics_hz=physics_hz,
            control_hz=control_hz,
            episode_seconds=episode_seconds,
            period=period,
            radius=radius,
            max_joint_speed=max_joint_speed,
            render_mode=render_mode,
        )
        check_rates(physics_hz, control_hz)
        check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        self.physics_hz, self.control_hz = int(physics_hz), int(control_hz)
        self.substeps = self.physics_hz // self.control_hz
        self.max_episode_steps = max(1, int(round(episode_seconds * control_hz)))
        self.period, self.radius, self.max_joint_speed = float(period), float(radius), float(max_joint_speed)
        self.render_mode = render_mode

        self.client = p.connect(p.DIRECT)
        p.setTimeStep(1.0 / self.physics_hz, physicsClientId=self.client)
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        self.robot = p.loadURDF(
            pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf", useFixedBase=True, physicsClientId=self.client
        )
        self.joints = list(range(7))
        info = [p.getJointInfo(self.robot, j, physicsClientId=self.client) for j in self.joints]
        self.joint_low = np.array([row[8] for row in info])
        self.joint_high = np.array([row[9] for row in info])
        self.max_force = [float(row[10]) for row in info]
        self.links = [objective["link"] for objective in OBJECTIVES]
        self.action_groups = [len(objective["joints"]) for objective in OBJECTIVES]

        self.action_space = spaces.Box(-1.0, 1.0, (7,), dtype=np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, (7 + 7 + 3 * len(OBJECTIVES) + 2,), dtype=np.float32)
        self.reward_space = spaces.Box(-np.inf, np.inf, (len(OBJECTIVES),), dtype=np.float32)
        self._set_joints(HOME)
        self.centers = self._link_positions()  # the paths circle the links' home positions
        self._phase_offsets = np.zeros(len(OBJECTIVES))
        self._steps = 0

    def _set_joints(self, angles: np.ndarray) -> None:
        for joint, angle in zip(self.joints, angles):
            p.resetJointState(self.robot, joint, float(angle), 0.0, physicsClientId=self.client)

    def _link_positions(self) -> np.ndarray:
        states = p.getLinkStates(self.robot, self.links, physicsClientId=self.client)
        return np.array([state[4] for state in states])

    def targets(self, time: float | None = None) -> np.ndarray:
        """The sub-targets at ``time`` (s; default: now), (3, 3): each circles its centre, out of phase."""
        time = self._steps / self.control_hz if time is None else time
        angle = 2.0 * np.pi * time / self.period + self._phase_offsets
        offsets = np.stack([np.cos(angle), np.sin(angle), 0.5 * np.sin(2.0 * angle)], axis=1)
        return self.centers + self.radius * offsets

    def _observation(self) -> np.ndarray:
        states = p.getJointStates(self.robot, self.joints, physicsClientId=self.client)
        angles = np.array([state[0] for state in states])
        speeds = np.array([state[1] for state in states])
        scaled_angles = 2.0 * (angles - self.joint_low) / (self.joint_high - self.joint_low) - 1.0
        to_targets = (self.targets() - self._link_positions()).reshape(-1)
        phase = 2.0 * np.pi * self._steps / (self.control_hz * self.period)
        obs = np.concatenate([scaled_angles, speeds / self.max_joint_speed, to_targets, [np.sin(phase), np.cos(phase)]])
        return np.clip(obs, -1.0, 1.0).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._steps = 0
        self._set_joints(HOME + self.np_random.uniform(-0.05, 0.05, 7))
        self._phase_offsets = self.np_random.uniform(0.0, 2.0 * np.pi) + np.arange(len(OBJECTIVES)) * 2.0 * np.pi / len(
            OBJECTIVES
        )
        return self._observation(), self._info(np.zeros(len(OBJECTIVES)))

    def _info(self, rewards: np.ndarray) -> dict[str, Any]:
        return {
            "reward_vector": rewards.astype(np.float32),
            "alive": np.ones(len(OBJECTIVES), dtype=bool),
            "targets": self.targets(),
            "link_positions": self._link_positions(),
        }

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape or not np.isfinite(action).all():
            raise ValueError(f"action must be {self.action_space.shape[0]} finite numbers, got {action.tolist()}")
        velocities = (np.clip(action, -1.0, 1.0) * self.max_joint_speed).tolist()
        p.setJointMotorControlArray(
            self.robot,
            self.joints,
            p.VELOCITY_CONTROL,
            targetVelocities=velocities,
            forces=self.max_force,
            physicsClientId=self.client,
        )
        for _ in range(self.substeps):
            p.stepSimulation(physicsClientId=self.client)
        self._steps += 1
        distances = np.linalg.norm(self.targets() - self._link_positions(), axis=1)
        rewards = -distances
        info = self._info(rewards)
        truncated = self._steps >= self.max_episode_steps
        return self._observation(), float(rewards.sum()), False, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return camera_frame(self.client, (320, 240), eye=(1.6, -1.2, 1.3), look_at=(0.0, 0.0, 0.6), far=10.0)

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None
