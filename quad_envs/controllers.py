"""The onboard "firmware" of the direction action model: velocity commands to rotor thrusts."""

import numpy as np

from quad_envs.model import QuadrotorModel


def rotation_matrices(quaternions: np.ndarray) -> np.ndarray:
    """
    Rotation matrices (body to world) of xyzw quaternions.

    :param quaternions: (n, 4)
    :return: (n, 3, 3)
    """
    x, y, z, w = quaternions[:, 0], quaternions[:, 1], quaternions[:, 2], quaternions[:, 3]
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    return np.stack(
        [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
         2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
         2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)],
        axis=1,
    ).reshape(-1, 3, 3)


_VEE_ROWS, _VEE_COLS = np.array([2, 0, 1]), np.array([1, 2, 0])


class VelocityController:
    """
    Tracks a velocity command per drone and holds position when the command is zero (vectorized over drones).

    Outer loop, once per control step (:meth:`plan`): a reference position integrates the commanded velocity;
    a PD law on position and velocity gives the desired acceleration (tilt-limited), hence the desired thrust
    vector and attitude (zero yaw). Inner loop, every physics substep (:meth:`rotor_thrusts`): a geometric
    attitude controller on SO(3) (Lee et al., 2010) gives body torques, the inverse rotor mixer rotor thrusts,
    clipped to what the rotors can do.

    :param model: the quadrotor
    :param n_drones: number of drones
    :param max_speed: speed of a unit command, m/s
    :param max_tilt: largest commanded tilt, rad
    """

    def __init__(self, model: QuadrotorModel, n_drones: int, max_speed: float = 1.0, max_tilt: float = np.radians(30.0)):
        self.model = model
        self.max_speed = max_speed
        self.max_tilt = max_tilt
        self.kp, self.kv = 4.0, 4.0  # position loop: ~2 rad/s, damping 1
        self.k_attitude, self.k_rate = 400.0, 36.0  # attitude loop: ~20 rad/s, damping 0.9 (per unit inertia)
        self.max_reference_error = 0.3  # m: the reference never runs further ahead than this
        self.inertia = np.asarray(model.inertia)
        self._torque_gains = (-0.5 * self.k_attitude * self.inertia, -self.k_rate * self.inertia)
        self.reference = np.zeros((n_drones, 3))
        self.force = np.zeros((n_drones, 3))
        self.attitude = np.tile(np.eye(3), (n_drones, 1, 1))

    def reset(self, positions: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Set the reference positions of (the masked) drones to their current positions."""
        if mask is None:
            self.reference = positions.copy()
        else:
            self.reference[mask] = positions[mask]

    def plan(self, command: np.ndarray, dt: float, pos: np.ndarray, vel: np.ndarray) -> None:
        """
        The outer loop: desired thrust vector and attitude for the next ``dt``.

        :param command: (n, 3) velocity commands in [-1, 1] (times ``max_speed``)
        :param dt: control period, s
        :param pos: (n, 3) positions
        :param vel: (n, 3) world-frame velocities
        """
        g = self.model.gravity
        velocity_ref = self.max_speed * np.clip(command, -1.0, 1.0)
        self.reference += velocity_ref * dt
        error = self.reference - pos
        distance = np.linalg.norm(error, axis=1, keepdims=True)
        error *= np.minimum(1.0, self.max_reference_error / np.maximum(distance, 1e-9))
        self.reference = pos + error

        accel = self.kp * error + self.kv * (velocity_ref - vel)
        horizontal = np.linalg.norm(accel[:, :2], axis=1, keepdims=True)
        accel[:, :2] *= np.minimum(1.0, g * np.tan(self.max_tilt) / np.maximum(horizontal, 1e-9))
        accel[:, 2] = np.clip(accel[:, 2], -0.6 * g, (self.model.thrust_to_weight * np.cos(self.max_tilt) - 1.0) * g)
        self.force = self.model.mass * (accel + np.array([0.0, 0.0, g]))

        b3 = self.force / np.linalg.norm(self.force, axis=1, keepdims=True)
        b2 = np.cross(b3, np.array([1.0, 0.0, 0.0]))
        b2 /= np.linalg.norm(b2, axis=1, keepdims=True)
        self.attitude = np.stack([np.cross(b2, b3), b2, b3], axis=-1)

    def rotor_thrusts(self, rot: np.ndarray, ang_vel: np.ndarray) -> np.ndarray:
        """
        The inner loop.

        :param rot: (n, 3, 3) body-to-world rotations
        :param ang_vel: (n, 3) world-frame angular velocities
        :return: (n, 4) rotor thrusts, N
        """
        wrench = np.empty((rot.shape[0], 4))
        wrench[:, 0] = (self.force * rot[:, :, 2]).sum(axis=1)
        relative = self.attitude.transpose(0, 2, 1) @ rot
        err_rot = relative[:, _VEE_ROWS, _VEE_COLS] - relative[:, _VEE_COLS, _VEE_ROWS]  # twice vee(R_d^T R - R^T R_d)/2
        rate_body = (ang_vel[:, None, :] @ rot)[:, 0]
        wrench[:, 1:] = self._torque_gains[0] * err_rot + self._torque_gains[1] * rate_body
        return np.clip(wrench @ self.model.allocation_inverse.T, 0.0, self.model.max_rotor_thrust)
