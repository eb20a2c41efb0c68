"""The onboard "firmware" of the direction action model: velocity commands to rotor thrusts."""

import numpy as np

from quad_envs.model import QuadrotorModel


def _quadratic_form() -> np.ndarray:
    """(16, 9) matrix C with R(q).flat = (q q^T).flat @ C + [1, 0, 0, 0, 1, 0, 0, 0, 1] for unit xyzw q."""
    c = np.zeros((4, 4, 3, 3))
    x, y, z, w = range(4)
    for (a, b), (i, j), factor in [
        ((y, y), (0, 0), -2), ((z, z), (0, 0), -2), ((x, y), (0, 1), 2), ((w, z), (0, 1), -2),
        ((x, z), (0, 2), 2), ((w, y), (0, 2), 2), ((x, y), (1, 0), 2), ((w, z), (1, 0), 2),
        ((x, x), (1, 1), -2), ((z, z), (1, 1), -2), ((y, z), (1, 2), 2), ((w, x), (1, 2), -2),
        ((x, z), (2, 0), 2), ((w, y), (2, 0), -2), ((y, z), (2, 1), 2), ((w, x), (2, 1), 2),
        ((x, x), (2, 2), -2), ((y, y), (2, 2), -2),
    ]:
        c[a, b, i, j] += factor
    return c.reshape(16, 9)


_ROTATION_FORM = _quadratic_form()
_IDENTITY_FLAT = np.eye(3).reshape(9)


def rotation_matrices(quaternions: np.ndarray) -> np.ndarray:
    """
    Rotation matrices (body to world) of unit xyzw quaternions.

    :param quaternions: (n, 4)
    :return: (n, 3, 3)
    """
    outer = (quaternions[:, :, None] * quaternions[:, None, :]).reshape(-1, 16)
    return (outer @ _ROTATION_FORM + _IDENTITY_FLAT).reshape(-1, 3, 3)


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
        self.mixer = np.ascontiguousarray(model.allocation_inverse.T)  # [thrust, torques] -> rotor thrusts
        self.torque_gains = np.stack([-0.5 * self.k_attitude * self.inertia, -self.k_rate * self.inertia])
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

        :param command: (n, 3) velocity commands in [-1, 1] (times ``max_speed``), already clipped
        :param dt: control period, s
        :param pos: (n, 3) positions
        :param vel: (n, 3) world-frame velocities
        """
        g = self.model.gravity
        velocity_ref = self.max_speed * command
        error = self.reference + velocity_ref * dt - pos
        distance = np.sqrt((error**2).sum(axis=1, keepdims=True))
        error *= np.minimum(1.0, self.max_reference_error / np.maximum(distance, 1e-9))
        self.reference = pos + error

        accel = self.kp * error + self.kv * (velocity_ref - vel)
        horizontal = np.sqrt((accel[:, :2] ** 2).sum(axis=1, keepdims=True))
        accel[:, :2] *= np.minimum(1.0, g * np.tan(self.max_tilt) / np.maximum(horizontal, 1e-9))
        accel[:, 2] = np.minimum(np.maximum(accel[:, 2], -0.6 * g), (self.model.thrust_to_weight * np.cos(self.max_tilt) - 1.0) * g)
        self.force = self.model.mass * (accel + np.array([0.0, 0.0, g]))

        # Desired attitude: body z along the force, zero yaw (body x in the world x-z plane).
        b3 = self.force / np.sqrt((self.force**2).sum(axis=1, keepdims=True))
        b2 = np.zeros_like(b3)  # b3 x world x
        b2[:, 1], b2[:, 2] = b3[:, 2], -b3[:, 1]
        b2 /= np.sqrt((b2**2).sum(axis=1, keepdims=True))
        attitude = np.empty((len(b3), 3, 3))
        attitude[:, 0, 0] = b2[:, 1] * b3[:, 2] - b2[:, 2] * b3[:, 1]  # b1 = b2 x b3 (b2 has no x part)
        attitude[:, 1, 0] = b2[:, 2] * b3[:, 0]
        attitude[:, 2, 0] = -b2[:, 1] * b3[:, 0]
        attitude[:, :, 1], attitude[:, :, 2] = b2, b3
        self.attitude = attitude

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
        wrench[:, 1:] = self.torque_gains[0] * err_rot + self.torque_gains[1] * rate_body
        return np.minimum(np.maximum(wrench @ self.mixer, 0.0), self.model.max_rotor_thrust)
