"""
The batched physics backend: every drone of every env integrated in one compiled loop, as Bullet integrates them.

PyBullet's ``createMultiBody`` makes a ``btMultiBody`` with a floating base. Its step, for a body in free flight
(checked against Bullet in ``tests/test_batched.py``): the external force and torque (given in the body frame,
``LINK_FRAME``) are turned into the world frame with the orientation at the start of the step; semi-implicit
Euler then updates the velocities first, ``v += dt (F / m + g)``, ``w += dt I_w^-1 (tau - w x I_w w)`` (the
gyroscopic term explicit, ``I_w = R I R^T``), and the pose with the new velocities: ``p += dt v`` and the
quaternion by the exponential map of ``w dt`` (world frame, ``q <- dq(w dt) q``, the rotation of one step limited
to pi / 4, renormalized). Contacts are not modelled: the envs end or remove a drone at the ground before it
touches it, and sphere collisions are the task's.

numba compiles the loops once per machine (``cache=True``: later processes load them from ``__pycache__``).
"""

import math

import numba as nb
import numpy as np

from quad_envs.model import QuadrotorModel

_QUARTER_PI = 0.25 * math.pi  # Bullet's ANGULAR_MOTION_THRESHOLD


@nb.njit(cache=True)
def _rotation(s: np.ndarray, r: np.ndarray) -> None:
    """Body-to-world rotation of the xyzw quaternion ``s[3:7]`` into the (3, 3) ``r``."""
    x, y, z, w = s[3], s[4], s[5], s[6]
    r[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[0, 1] = 2.0 * (x * y - w * z)
    r[0, 2] = 2.0 * (x * z + w * y)
    r[1, 0] = 2.0 * (x * y + w * z)
    r[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[1, 2] = 2.0 * (y * z - w * x)
    r[2, 0] = 2.0 * (x * z - w * y)
    r[2, 1] = 2.0 * (y * z + w * x)
    r[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@nb.njit(cache=True)
def _body_wrench(s, r, rotor, wind, drag, allocation, out):
    """Body-frame force (rotor thrust plus airspeed drag) and torque of one drone: ``out[0:3]``, ``out[3:6]``."""
    thrust = 0.0
    for k in range(4):
        thrust += allocation[0, k] * rotor[k]
    for a in range(3):
        torque = 0.0
        for k in range(4):
            torque += allocation[a + 1, k] * rotor[k]
        out[3 + a] = torque
    ax, ay, az = drag * (wind[0] - s[7]), drag * (wind[1] - s[8]), drag * (wind[2] - s[9])
    for a in range(3):  # R^T (drag airspeed)
        out[a] = r[0, a] * ax + r[1, a] * ay + r[2, a] * az
    out[2] += thrust


@nb.njit(cache=True)
def _integrate(s, r, wrench, mass, inertia, gravity, dt):
    """One Bullet step of one free body: ``s`` (13,) updated in place; ``r`` its rotation at the step's start."""
    fx, fy, fz = wrench[0], wrench[1], wrench[2]
    for a in range(3):
        s[7 + a] += dt * (r[a, 0] * fx + r[a, 1] * fy + r[a, 2] * fz) / mass
    s[9] -= dt * gravity
    # Angular: in the body frame, w_b = R^T w; w += dt R I^-1 (tau_b - w_b x I w_b).
    wx, wy, wz = s[10], s[11], s[12]
    bx = r[0, 0] * wx + r[1, 0] * wy + r[2, 0] * wz
    by = r[0, 1] * wx + r[1, 1] * wy + r[2, 1] * wz
    bz = r[0, 2] * wx + r[1, 2] * wy + r[2, 2] * wz
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    dx = dt * (wrench[3] - (by * iz * bz - bz * iy * by)) / ix
    dy = dt * (wrench[4] - (bz * ix * bx - bx * iz * bz)) / iy
    dz = dt * (wrench[5] - (bx * iy * by - by * ix * bx)) / iz
    for a in range(3):
        s[10 + a] += r[a, 0] * dx + r[a, 1] * dy + r[a, 2] * dz
    for a in range(3):
        s[a] += dt * s[7 + a]
    # Orientation: the exponential map of w dt, as btMultiBody's quaternion update.
    wx, wy, wz = s[10], s[11], s[12]
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle * dt > _QUARTER_PI:
        angle = _QUARTER_PI / dt
    if angle < 0.001:
        scale = 0.5 * dt - dt * dt * dt * 0.020833333333 * angle * angle
    else:
        scale = math.sin(0.5 * angle * dt) / angle
    ux, uy, uz, uw = wx * scale, wy * scale, wz * scale, math.cos(0.5 * angle * dt)
    x, y, z, w = s[3], s[4], s[5], s[6]
    nx = uw * x + ux * w + uy * z - uz * y
    ny = uw * y - ux * z + uy * w + uz * x
    nz = uw * z + ux * y - uy * x + uz * w
    nw = uw * w - ux * x - uy * y - uz * z
    norm = math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
    s[3], s[4], s[5], s[6] = nx / norm, ny / norm, nz / norm, nw / norm


@nb.njit(cache=True)
def advance_motor(state, alive, rotor_thrust, wind, substeps, dt, mass, inertia, gravity, drag, allocation):
    """
    One control step of rotor commands for every alive drone: thrusts and drag held over the ``substeps``.

    :param state: (M, 13) per drone position, xyzw quaternion, velocity, angular velocity; updated in place
    :param alive: (M,) which drones fly (the others are not moved)
    :param rotor_thrust: (M, 4) rotor thrusts, N
    :param wind: (M, 3) wind velocity, m/s
    """
    r = np.empty((3, 3))
    wrench = np.empty(6)
    for m in range(state.shape[0]):
        if not alive[m]:
            continue
        s = state[m]
        _rotation(s, r)
        _body_wrench(s, r, rotor_thrust[m], wind[m], drag, allocation, wrench)
        for _ in range(substeps):
            _rotation(s, r)
            _integrate(s, r, wrench, mass, inertia, gravity, dt)


@nb.njit(cache=True)
def advance_direction(state, alive, force, attitude, wind, substeps, dt, mass, inertia, gravity, drag, allocation,
                      mixer, torque_gains, max_thrust, rotor_thrust):
    """
    One control step of the direction action model: the attitude loop of
    :meth:`quad_envs.controllers.VelocityController.rotor_thrusts` and the body wrench at every substep.

    :param force: (M, 3) the outer loop's desired force (world frame), N
    :param attitude: (M, 3, 3) the outer loop's desired attitude
    :param mixer: (4, 4) from [thrust, torques] to rotor thrusts (``allocation_inverse.T``)
    :param torque_gains: (2, 3) attitude and rate gains times the inertia
    :param rotor_thrust: (M, 4) out: the last substep's rotor thrusts, N
    """
    r = np.empty((3, 3))
    wrench = np.empty(6)
    command = np.empty(4)
    for m in range(state.shape[0]):
        if not alive[m]:
            continue
        s, a, f, rotor = state[m], attitude[m], force[m], rotor_thrust[m]
        for _ in range(substeps):
            _rotation(s, r)
            command[0] = f[0] * r[0, 2] + f[1] * r[1, 2] + f[2] * r[2, 2]
            for i in range(3):
                # twice vee(R_d^T R - R^T R_d) / 2 and the body rates R^T w
                i1, i2 = (i + 2) % 3, (i + 1) % 3  # rows (2, 0, 1), columns (1, 2, 0)
                error = 0.0
                for k in range(3):
                    error += a[k, i1] * r[k, i2] - a[k, i2] * r[k, i1]
                rate = r[0, i] * s[10] + r[1, i] * s[11] + r[2, i] * s[12]
                command[1 + i] = torque_gains[0, i] * error + torque_gains[1, i] * rate
            for k in range(4):
                thrust = 0.0
                for j in range(4):
                    thrust += command[j] * mixer[j, k]
                rotor[k] = min(max(thrust, 0.0), max_thrust)
            _body_wrench(s, r, rotor, wind[m], drag, allocation, wrench)
            _integrate(s, r, wrench, mass, inertia, gravity, dt)


class BatchedPhysics:
    """
    The physics of ``n_envs`` x ``n_drones`` quadrotors as arrays: the compiled loops above on a state of shape
    (E, N, 13), the layout of :meth:`quad_envs.bullet.BulletFleet.states`.

    :param model: the quadrotor
    :param physics_hz: integration rate
    :param drag_coefficient: airspeed drag, kg/s
    """

    def __init__(self, model: QuadrotorModel, physics_hz: int, drag_coefficient: float):
        self.model = model
        self.dt = 1.0 / physics_hz
        self.drag = float(drag_coefficient)
        self.inertia = np.asarray(model.inertia, dtype=float)
        self.allocation = np.ascontiguousarray(model.allocation)

    def advance_motor(self, state: np.ndarray, alive: np.ndarray, rotor_thrust: np.ndarray, wind: np.ndarray,
                      substeps: int) -> None:
        """Rotor thrusts (E, N, 4) and drag held over ``substeps``; ``state`` (E, N, 13) updated in place."""
        m = self.model
        advance_motor(state.reshape(-1, 13), alive.reshape(-1), np.ascontiguousarray(rotor_thrust).reshape(-1, 4),
                      np.ascontiguousarray(wind).reshape(-1, 3), substeps, self.dt, m.mass, self.inertia, m.gravity,
                      self.drag, self.allocation)

    def advance_direction(self, state: np.ndarray, alive: np.ndarray, controller, wind: np.ndarray, substeps: int) -> np.ndarray:
        """
        The attitude loop of ``controller`` (a planned :class:`~quad_envs.controllers.VelocityController` over the
        E x N drones) at every substep; returns the last substep's rotor thrusts, (E, N, 4).
        """
        m = self.model
        rotor = np.zeros(state.shape[:-1] + (4,))
        advance_direction(state.reshape(-1, 13), alive.reshape(-1), np.ascontiguousarray(controller.force),
                          np.ascontiguousarray(controller.attitude), np.ascontiguousarray(wind).reshape(-1, 3), substeps,
                          self.dt, m.mass, self.inertia, m.gravity, self.drag, self.allocation, controller.mixer,
                          controller.torque_gains, m.max_rotor_thrust, rotor.reshape(-1, 4))
        return rotor
