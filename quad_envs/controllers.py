"""The onboard "firmware" of the direction action model: velocity commands to rotor thrusts."""

import math

import numpy as np

from quad_envs.jit import exact_inline, exact_jit
from quad_envs.model import QuadrotorModel


def _quadratic_form() -> np.ndarray:
    """(16, 9) matrix C with R(q).flat = (q q^T).flat @ C + [1, 0, 0, 0, 1, 0, 0, 0, 1] for unit xyzw q."""
    c = np.zeros((4, 4, 3, 3))
    x, y, z, w = range(4)
    for (a, b), (i, j), factor in [
        ((y, y), (0, 0), -2),
        ((z, z), (0, 0), -2),
        ((x, y), (0, 1), 2),
        ((w, z), (0, 1), -2),
        ((x, z), (0, 2), 2),
        ((w, y), (0, 2), 2),
        ((x, y), (1, 0), 2),
        ((w, z), (1, 0), 2),
        ((x, x), (1, 1), -2),
        ((z, z), (1, 1), -2),
        ((y, z), (1, 2), 2),
        ((w, x), (1, 2), -2),
        ((x, z), (2, 0), 2),
        ((w, y), (2, 0), -2),
        ((y, z), (2, 1), 2),
        ((w, x), (2, 1), 2),
        ((x, x), (2, 2), -2),
        ((y, y), (2, 2), -2),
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

    def reset(self, positions: np.ndarray, drones: np.ndarray | None = None) -> None:
        """Set the reference positions of the drones ``drones`` (a mask or indices; None: all) to their current positions."""
        if drones is None:
            self.reference = positions.copy()
        else:
            self.reference[drones] = positions[drones]

    def plan(self, command: np.ndarray, dt: float, pos: np.ndarray, vel: np.ndarray) -> None:
        """
        The outer loop (:func:`plan_drones`): desired thrust vector and attitude for the next ``dt``.

        :param command: (n, 3) velocity commands in [-1, 1] (times ``max_speed``), already clipped
        :param dt: control period, s
        :param pos: (n, 3) positions
        :param vel: (n, 3) world-frame velocities
        """
        m = self.model
        limits = np.array(
            [
                m.gravity * np.tan(self.max_tilt),
                -0.6 * m.gravity,
                (m.thrust_to_weight * np.cos(self.max_tilt) - 1.0) * m.gravity,
            ]
        )
        plan_drones(
            np.asarray(command, dtype=float),
            dt,
            np.asarray(pos, dtype=float),  # views of the state are read as they are, not copied
            np.asarray(vel, dtype=float),
            self.max_speed,
            self.kp,
            self.kv,
            self.max_reference_error,
            limits,
            m.mass,
            m.gravity,
            self.reference,
            self.force,
            self.attitude,
        )

    def rotor_thrusts(self, rot: np.ndarray, ang_vel: np.ndarray) -> np.ndarray:
        """
        The inner loop (:func:`attitude_rotor_thrusts` for every drone).

        :param rot: (n, 3, 3) body-to-world rotations
        :param ang_vel: (n, 3) world-frame angular velocities
        :return: (n, 4) rotor thrusts, N
        """
        out = np.empty((len(rot), 4))
        _rotor_thrusts(
            np.ascontiguousarray(rot).reshape(-1, 9),
            np.ascontiguousarray(ang_vel),
            self.force,
            self.attitude,
            self.torque_gains,
            self.mixer,
            self.model.max_rotor_thrust,
            out,
        )
        return out


_inline = exact_inline


@exact_jit
def plan_drones(
    command, dt, pos, vel, max_speed, kp, kv, max_reference_error, limits, mass, gravity, reference, force, attitude
):
    """
    The outer loop of :class:`VelocityController` for each drone: the reference position integrates the
    commanded velocity (never more than ``max_reference_error`` ahead), a PD law gives the desired acceleration
    (horizontal part at most ``limits[0]``, vertical within ``limits[1:]``), hence the desired force (world frame)
    and attitude (body z along the force, zero yaw: body x in the world x-z plane). Updates ``reference``,
    ``force`` (n, 3) and ``attitude`` (n, 3, 3) in place.
    """
    for m in range(len(command)):
        vx, vy, vz = max_speed * command[m, 0], max_speed * command[m, 1], max_speed * command[m, 2]
        ex = reference[m, 0] + vx * dt - pos[m, 0]
        ey = reference[m, 1] + vy * dt - pos[m, 1]
        ez = reference[m, 2] + vz * dt - pos[m, 2]
        shrink = min(1.0, max_reference_error / max(math.sqrt(ex * ex + ey * ey + ez * ez), 1e-9))
        ex, ey, ez = ex * shrink, ey * shrink, ez * shrink
        reference[m, 0], reference[m, 1], reference[m, 2] = pos[m, 0] + ex, pos[m, 1] + ey, pos[m, 2] + ez
        ax, ay, az = kp * ex + kv * (vx - vel[m, 0]), kp * ey + kv * (vy - vel[m, 1]), kp * ez + kv * (vz - vel[m, 2])
        shrink = min(1.0, limits[0] / max(math.sqrt(ax * ax + ay * ay), 1e-9))
        ax, ay, az = ax * shrink, ay * shrink, min(max(az, limits[1]), limits[2])
        fx, fy, fz = mass * ax, mass * ay, mass * (az + gravity)
        force[m, 0], force[m, 1], force[m, 2] = fx, fy, fz
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        b3x, b3y, b3z = fx / norm, fy / norm, fz / norm
        norm = math.sqrt(b3z * b3z + b3y * b3y)  # b2 = b3 x world x, normalized
        b2y, b2z = b3z / norm, -b3y / norm
        d = attitude[m]
        d[0, 0], d[1, 0], d[2, 0] = b2y * b3z - b2z * b3y, b2z * b3x, -b2y * b3x  # b1 = b2 x b3 (b2 has no x part)
        d[0, 1], d[1, 1], d[2, 1] = 0.0, b2y, b2z
        d[0, 2], d[1, 2], d[2, 2] = b3x, b3y, b3z


@_inline
def attitude_rotor_thrusts(r, wx, wy, wz, f, d, g, x, max_thrust):
    """
    The inner loop of :class:`VelocityController` for one drone: a geometric attitude controller on SO(3)
    (Lee et al., 2010) gives body torques, the inverse rotor mixer rotor thrusts, clipped to what the rotors can do.

    :param r: the body-to-world rotation, row by row (9 values)
    :param wx: world-frame angular velocity (with ``wy``, ``wz``)
    :param f: (3,) the desired force (world frame)
    :param d: (3, 3) the desired attitude
    :param g: (2, 3) attitude and rate gains times the inertia
    :param x: (4, 4) mixer, from [thrust, torques] to rotor thrusts
    :return: the four rotor thrusts, N
    """
    c0 = f[0] * r[2] + f[1] * r[5] + f[2] * r[8]
    # twice vee(R_d^T R - R^T R_d) / 2 (rows 2, 0, 1 and columns 1, 2, 0 of R_d^T R) and the body rates R^T w
    e0 = d[0, 2] * r[1] + d[1, 2] * r[4] + d[2, 2] * r[7] - (d[0, 1] * r[2] + d[1, 1] * r[5] + d[2, 1] * r[8])
    e1 = d[0, 0] * r[2] + d[1, 0] * r[5] + d[2, 0] * r[8] - (d[0, 2] * r[0] + d[1, 2] * r[3] + d[2, 2] * r[6])
    e2 = d[0, 1] * r[0] + d[1, 1] * r[3] + d[2, 1] * r[6] - (d[0, 0] * r[1] + d[1, 0] * r[4] + d[2, 0] * r[7])
    c1 = g[0, 0] * e0 + g[1, 0] * (r[0] * wx + r[3] * wy + r[6] * wz)
    c2 = g[0, 1] * e1 + g[1, 1] * (r[1] * wx + r[4] * wy + r[7] * wz)
    c3 = g[0, 2] * e2 + g[1, 2] * (r[2] * wx + r[5] * wy + r[8] * wz)
    f0 = min(max(c0 * x[0, 0] + c1 * x[1, 0] + c2 * x[2, 0] + c3 * x[3, 0], 0.0), max_thrust)
    f1 = min(max(c0 * x[0, 1] + c1 * x[1, 1] + c2 * x[2, 1] + c3 * x[3, 1], 0.0), max_thrust)
    f2 = min(max(c0 * x[0, 2] + c1 * x[1, 2] + c2 * x[2, 2] + c3 * x[3, 2], 0.0), max_thrust)
    f3 = min(max(c0 * x[0, 3] + c1 * x[1, 3] + c2 * x[2, 3] + c3 * x[3, 3], 0.0), max_thrust)
    return f0, f1, f2, f3


@exact_jit
def _rotor_thrusts(rot, ang_vel, force, attitude, gains, mixer, max_thrust, out):
    for m in range(len(rot)):
        r = (rot[m, 0], rot[m, 1], rot[m, 2], rot[m, 3], rot[m, 4], rot[m, 5], rot[m, 6], rot[m, 7], rot[m, 8])
        out[m] = attitude_rotor_thrusts(
            r, ang_vel[m, 0], ang_vel[m, 1], ang_vel[m, 2], force[m], attitude[m], gains, mixer, max_thrust
        )
