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

from quad_envs.controllers import attitude_rotor_thrusts
from quad_envs.model import QuadrotorModel

_QUARTER_PI = 0.25 * math.pi  # Bullet's ANGULAR_MOTION_THRESHOLD


_FAST = {"reassoc", "contract", "arcp", "nsz", "afn"}  # no nnan, ninf: non-finite states stay visible
_jit = nb.njit(cache=True, error_model="numpy", fastmath=_FAST)
_inline = nb.njit(cache=True, error_model="numpy", inline="always", fastmath=_FAST)


@_inline
def _rotation(x, y, z, w):
    """Body-to-world rotation of the xyzw quaternion, row by row (9 values)."""
    return (
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )


@_inline
def _body_wrench(s, r, f0, f1, f2, f3, wind, drag, allocation):
    """Body-frame force (rotor thrust plus airspeed drag) and torque of one drone from its rotor thrusts f0..f3."""
    a = allocation
    thrust = a[0, 0] * f0 + a[0, 1] * f1 + a[0, 2] * f2 + a[0, 3] * f3
    tx = a[1, 0] * f0 + a[1, 1] * f1 + a[1, 2] * f2 + a[1, 3] * f3
    ty = a[2, 0] * f0 + a[2, 1] * f1 + a[2, 2] * f2 + a[2, 3] * f3
    tz = a[3, 0] * f0 + a[3, 1] * f1 + a[3, 2] * f2 + a[3, 3] * f3
    ax, ay, az = drag * (wind[0] - s[7]), drag * (wind[1] - s[8]), drag * (wind[2] - s[9])
    fx = r[0] * ax + r[3] * ay + r[6] * az  # R^T (drag airspeed)
    fy = r[1] * ax + r[4] * ay + r[7] * az
    fz = r[2] * ax + r[5] * ay + r[8] * az + thrust
    return fx, fy, fz, tx, ty, tz


@_inline
def _integrate(s, r, wrench, mass, ix, iy, iz, gravity, dt):
    """One Bullet step of one free body: ``s`` (13,) updated in place; ``r`` its rotation at the step's start."""
    fx, fy, fz, tx, ty, tz = wrench
    step = dt / mass
    s[7] += step * (r[0] * fx + r[1] * fy + r[2] * fz)
    s[8] += step * (r[3] * fx + r[4] * fy + r[5] * fz)
    s[9] += step * (r[6] * fx + r[7] * fy + r[8] * fz) - dt * gravity
    # Angular: in the body frame, w_b = R^T w; w += dt R I^-1 (tau_b - w_b x I w_b).
    wx, wy, wz = s[10], s[11], s[12]
    bx = r[0] * wx + r[3] * wy + r[6] * wz
    by = r[1] * wx + r[4] * wy + r[7] * wz
    bz = r[2] * wx + r[5] * wy + r[8] * wz
    dx = (dt / ix) * (tx - (by * iz * bz - bz * iy * by))  # dt / i: loop invariants, hoisted by the compiler
    dy = (dt / iy) * (ty - (bz * ix * bx - bx * iz * bz))
    dz = (dt / iz) * (tz - (bx * iy * by - by * ix * bx))
    wx += r[0] * dx + r[1] * dy + r[2] * dz
    wy += r[3] * dx + r[4] * dy + r[5] * dz
    wz += r[6] * dx + r[7] * dy + r[8] * dz
    s[10], s[11], s[12] = wx, wy, wz
    s[0] += dt * s[7]
    s[1] += dt * s[8]
    s[2] += dt * s[9]
    # Orientation: the exponential map of w dt, as btMultiBody's quaternion update.
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle * dt > _QUARTER_PI:
        angle = _QUARTER_PI / dt
    half = 0.5 * angle * dt
    if angle < 0.001:
        scale = 0.5 * dt - dt * dt * dt * 0.020833333333 * angle * angle
    elif half < 0.03:  # sin(h) / h by its series, exact in double precision here and cheaper than the library call
        h2 = half * half
        scale = 0.5 * dt * (1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0)))
    else:
        scale = math.sin(half) / angle
    if half < 0.03:  # cos(h) likewise
        h2 = half * half
        cos_half = 1.0 - h2 / 2.0 * (1.0 - h2 / 12.0 * (1.0 - h2 / 30.0 * (1.0 - h2 / 56.0)))
    else:
        cos_half = math.cos(half)
    ux, uy, uz, uw = wx * scale, wy * scale, wz * scale, cos_half
    x, y, z, w = s[3], s[4], s[5], s[6]
    nx = uw * x + ux * w + uy * z - uz * y
    ny = uw * y - ux * z + uy * w + uz * x
    nz = uw * z + ux * y - uy * x + uz * w
    nw = uw * w - ux * x - uy * y - uz * z
    inverse_norm = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
    s[3], s[4], s[5], s[6] = nx * inverse_norm, ny * inverse_norm, nz * inverse_norm, nw * inverse_norm


@_jit
def advance_motor(state, alive, rotor_thrust, wind, substeps, dt, mass, inertia, gravity, drag, allocation):
    """
    One control step of rotor commands for every alive drone: thrusts and drag held over the ``substeps``.

    :param state: (M, 13) per drone position, xyzw quaternion, velocity, angular velocity; updated in place
    :param alive: (M,) which drones fly (the others are not moved)
    :param rotor_thrust: (M, 4) rotor thrusts, N
    :param wind: (M, 3) wind velocity, m/s
    """
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    wrenches = np.empty((state.shape[0], 6))
    for m in range(state.shape[0]):
        s, f = state[m], rotor_thrust[m]
        r = _rotation(s[3], s[4], s[5], s[6])
        wrenches[m] = _body_wrench(s, r, f[0], f[1], f[2], f[3], wind[m], drag, allocation)
    for _ in range(substeps):  # drones in the inner loop: their independent chains overlap in the pipeline
        for m in range(state.shape[0]):
            if alive[m]:
                s, w = state[m], wrenches[m]
                r = _rotation(s[3], s[4], s[5], s[6])
                _integrate(s, r, (w[0], w[1], w[2], w[3], w[4], w[5]), mass, ix, iy, iz, gravity, dt)


@_jit
def advance_direction(
    state,
    alive,
    force,
    attitude,
    wind,
    substeps,
    dt,
    mass,
    inertia,
    gravity,
    drag,
    allocation,
    mixer,
    torque_gains,
    max_thrust,
    rotor_thrust,
):
    """
    One control step of the direction action model: the attitude loop of
    :meth:`quad_envs.controllers.VelocityController.rotor_thrusts` and the body wrench at every substep.

    :param force: (M, 3) the outer loop's desired force (world frame), N
    :param attitude: (M, 3, 3) the outer loop's desired attitude
    :param mixer: (4, 4) from [thrust, torques] to rotor thrusts (``allocation_inverse.T``)
    :param torque_gains: (2, 3) attitude and rate gains times the inertia
    :param rotor_thrust: (M, 4) out: the last substep's rotor thrusts, N
    """
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    g, x = torque_gains, mixer
    for _ in range(substeps):  # drones in the inner loop: their independent chains overlap in the pipeline
        for m in range(state.shape[0]):
            if not alive[m]:
                continue
            s, d, f, rotor = state[m], attitude[m], force[m], rotor_thrust[m]
            r = _rotation(s[3], s[4], s[5], s[6])
            f0, f1, f2, f3 = attitude_rotor_thrusts(r, s[10], s[11], s[12], f, d, g, x, max_thrust)
            wrench = _body_wrench(s, r, f0, f1, f2, f3, wind[m], drag, allocation)
            _integrate(s, r, wrench, mass, ix, iy, iz, gravity, dt)
            rotor[0], rotor[1], rotor[2], rotor[3] = f0, f1, f2, f3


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

    def place(self, e: int, i: int, position: np.ndarray) -> None:
        """Nothing to do: the state arrays are the bodies."""

    def park(self, e: int, i: int) -> None:
        """Nothing to do: a drone that is not alive is not integrated."""

    def place_fleets(self, envs: np.ndarray, starts: np.ndarray, present: np.ndarray) -> None:
        """Nothing to do (the task sets the state)."""

    def contact_pairs(self, e: int) -> set[tuple[int, int]]:
        raise NotImplementedError("the batched physics has no contacts: collision_model='sphere' only")

    def advance_motor(
        self, state: np.ndarray, alive: np.ndarray, rotor_thrust: np.ndarray, wind: np.ndarray, substeps: int
    ) -> None:
        """Rotor thrusts (E, N, 4) and drag held over ``substeps``; ``state`` (E, N, 13) updated in place."""
        m = self.model
        advance_motor(
            state.reshape(-1, 13),
            alive.reshape(-1),
            np.ascontiguousarray(rotor_thrust).reshape(-1, 4),
            np.ascontiguousarray(wind).reshape(-1, 3),
            substeps,
            self.dt,
            m.mass,
            self.inertia,
            m.gravity,
            self.drag,
            self.allocation,
        )

    def advance_direction(
        self, state: np.ndarray, alive: np.ndarray, controller, wind: np.ndarray, substeps: int
    ) -> np.ndarray:
        """
        The attitude loop of ``controller`` (a planned :class:`~quad_envs.controllers.VelocityController` over the
        E x N drones) at every substep; returns the last substep's rotor thrusts, (E, N, 4).
        """
        m = self.model
        rotor = np.zeros(state.shape[:-1] + (4,))
        advance_direction(
            state.reshape(-1, 13),
            alive.reshape(-1),
            np.ascontiguousarray(controller.force),
            np.ascontiguousarray(controller.attitude),
            np.ascontiguousarray(wind).reshape(-1, 3),
            substeps,
            self.dt,
            m.mass,
            self.inertia,
            m.gravity,
            self.drag,
            self.allocation,
            controller.mixer,
            controller.torque_gains,
            m.max_rotor_thrust,
            rotor.reshape(-1, 4),
        )
        return rotor
