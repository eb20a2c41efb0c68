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

numba compiles the loops once per machine (its settings: :mod:`quad_envs.jit`).
"""

import math

import numpy as np

from quad_envs.jit import fast_inline as _inline
from quad_envs.jit import fast_jit as _jit
from quad_envs.model import QuadrotorModel

_QUARTER_PI = 0.25 * math.pi  # Bullet's ANGULAR_MOTION_THRESHOLD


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


#: Drones per block of the work buffer. A block holds each quantity of its drones side by side (quantity k of lane j
#: at ``k * LANES + j``), so that every access of the integration loop is a constant offset from one block's start:
#: LLVM then vectorizes the loop over the lanes (4 drones per AVX2 instruction) without runtime alias checks, which
#: separate arrays, or rows of one array with a runtime stride, need in such numbers that it does not vectorize.
#: (It does not either when the loop body calls numba functions, even inlined ones: :func:`_integrator` is written
#: out in one piece.)
LANES = 16
#: Rows of a block: the state (13), the body wrench of rotor commands (6), the direction controller's force (3) and
#: attitude (9), the wind (3), alive (1.0 or 0.0), the last substep's rotor thrusts (4).
_STATE, _WRENCH, _FORCE, _ATTITUDE, _WIND, _ALIVE, _ROTOR, _ROWS = 0, 13, 19, 22, 31, 34, 35, 39


def _integrator(direction: bool):
    """
    The substeps of every drone on the work buffer: Bullet's free-body step with the body wrench held over the
    control step (rotor commands) or, with ``direction``, the attitude loop of
    :func:`quad_envs.controllers.attitude_rotor_thrusts` and the wrench (:func:`_body_wrench`) at every substep,
    written out here because LLVM vectorizes no loop that calls them (``tests/test_batched.py`` holds the two to
    the Bullet env's, which calls them).

    The quaternion's exponential map takes sin(h) / h and cos(h) of the half angle h (at most pi / 8 after Bullet's
    limit) from their Taylor series to h^12 and h^14, exact in double precision there: no branch, no library call.
    A drone that does not fly (alive 0.0, parked: a finite state) stays as it is: increments times the flag keep
    the update exact for one that flies; its quaternion is within an ulp of the new value.
    """

    @_jit
    def integrate(buf, substeps, dt, mass, ix, iy, iz, gravity, drag, a, x, g, max_thrust):
        L, rows = LANES, _ROWS * LANES
        step, cx, cy, cz, max_angle = dt / mass, dt / ix, dt / iy, dt / iz, _QUARTER_PI / dt
        for _ in range(substeps):  # blocks in the inner loops: their independent chains overlap in the pipeline
            for b in range(buf.shape[0] // rows):
                o = b * rows
                for j in range(L):
                    qx, qy, qz, qw = buf[o + 3 * L + j], buf[o + 4 * L + j], buf[o + 5 * L + j], buf[o + 6 * L + j]
                    vx, vy, vz = buf[o + 7 * L + j], buf[o + 8 * L + j], buf[o + 9 * L + j]
                    wx, wy, wz = buf[o + 10 * L + j], buf[o + 11 * L + j], buf[o + 12 * L + j]
                    alive = buf[o + _ALIVE * L + j]
                    r0, r1, r2 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy)
                    r3, r4, r5 = 2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx)
                    r6, r7, r8 = 2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
                    if direction:
                        f0, f1, f2 = buf[o + 19 * L + j], buf[o + 20 * L + j], buf[o + 21 * L + j]
                        d0, d1, d2 = buf[o + 22 * L + j], buf[o + 23 * L + j], buf[o + 24 * L + j]
                        d3, d4, d5 = buf[o + 25 * L + j], buf[o + 26 * L + j], buf[o + 27 * L + j]
                        d6, d7, d8 = buf[o + 28 * L + j], buf[o + 29 * L + j], buf[o + 30 * L + j]
                        c0 = f0 * r2 + f1 * r5 + f2 * r8
                        e0 = d2 * r1 + d5 * r4 + d8 * r7 - (d1 * r2 + d4 * r5 + d7 * r8)
                        e1 = d0 * r2 + d3 * r5 + d6 * r8 - (d2 * r0 + d5 * r3 + d8 * r6)
                        e2 = d1 * r0 + d4 * r3 + d7 * r6 - (d0 * r1 + d3 * r4 + d6 * r7)
                        c1 = g[0] * e0 + g[3] * (r0 * wx + r3 * wy + r6 * wz)
                        c2 = g[1] * e1 + g[4] * (r1 * wx + r4 * wy + r7 * wz)
                        c3 = g[2] * e2 + g[5] * (r2 * wx + r5 * wy + r8 * wz)
                        t0 = min(max(c0 * x[0] + c1 * x[4] + c2 * x[8] + c3 * x[12], 0.0), max_thrust)
                        t1 = min(max(c0 * x[1] + c1 * x[5] + c2 * x[9] + c3 * x[13], 0.0), max_thrust)
                        t2 = min(max(c0 * x[2] + c1 * x[6] + c2 * x[10] + c3 * x[14], 0.0), max_thrust)
                        t3 = min(max(c0 * x[3] + c1 * x[7] + c2 * x[11] + c3 * x[15], 0.0), max_thrust)
                        ax = drag * (buf[o + 31 * L + j] - vx)
                        ay = drag * (buf[o + 32 * L + j] - vy)
                        az = drag * (buf[o + 33 * L + j] - vz)
                        fx = r0 * ax + r3 * ay + r6 * az
                        fy = r1 * ax + r4 * ay + r7 * az
                        fz = r2 * ax + r5 * ay + r8 * az + a[0] * t0 + a[1] * t1 + a[2] * t2 + a[3] * t3
                        tx = a[4] * t0 + a[5] * t1 + a[6] * t2 + a[7] * t3
                        ty = a[8] * t0 + a[9] * t1 + a[10] * t2 + a[11] * t3
                        tz = a[12] * t0 + a[13] * t1 + a[14] * t2 + a[15] * t3
                        buf[o + 35 * L + j] = alive * t0
                        buf[o + 36 * L + j] = alive * t1
                        buf[o + 37 * L + j] = alive * t2
                        buf[o + 38 * L + j] = alive * t3
                    else:
                        fx, fy, fz = buf[o + 13 * L + j], buf[o + 14 * L + j], buf[o + 15 * L + j]
                        tx, ty, tz = buf[o + 16 * L + j], buf[o + 17 * L + j], buf[o + 18 * L + j]
                    # semi-implicit Euler: velocities first, then the pose with the new velocities
                    dvx = step * (r0 * fx + r1 * fy + r2 * fz)
                    dvy = step * (r3 * fx + r4 * fy + r5 * fz)
                    dvz = step * (r6 * fx + r7 * fy + r8 * fz) - dt * gravity
                    # angular, in the body frame: w_b = R^T w; w += dt R I^-1 (tau_b - w_b x I w_b)
                    bx = r0 * wx + r3 * wy + r6 * wz
                    by = r1 * wx + r4 * wy + r7 * wz
                    bz = r2 * wx + r5 * wy + r8 * wz
                    dx = cx * (tx - (by * iz * bz - bz * iy * by))
                    dy = cy * (ty - (bz * ix * bx - bx * iz * bz))
                    dz = cz * (tz - (bx * iy * by - by * ix * bx))
                    dwx = r0 * dx + r1 * dy + r2 * dz
                    dwy = r3 * dx + r4 * dy + r5 * dz
                    dwz = r6 * dx + r7 * dy + r8 * dz
                    nwx, nwy, nwz = wx + dwx, wy + dwy, wz + dwz
                    # orientation: the exponential map of w dt, as btMultiBody's quaternion update
                    half = 0.5 * dt * min(math.sqrt(nwx * nwx + nwy * nwy + nwz * nwz), max_angle)
                    h2 = half * half
                    sinc = 1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0 * (1.0 - h2 / 72.0 * (1.0 - h2 / 110.0 * (
                        1.0 - h2 / 156.0
                    )))))  # fmt: skip
                    uw = 1.0 - h2 / 2.0 * (1.0 - h2 / 12.0 * (1.0 - h2 / 30.0 * (1.0 - h2 / 56.0 * (1.0 - h2 / 90.0 * (
                        1.0 - h2 / 132.0 * (1.0 - h2 / 182.0)
                    )))))  # fmt: skip
                    ux, uy, uz = nwx * 0.5 * dt * sinc, nwy * 0.5 * dt * sinc, nwz * 0.5 * dt * sinc
                    nx = uw * qx + ux * qw + uy * qz - uz * qy
                    ny = uw * qy - ux * qz + uy * qw + uz * qx
                    nz = uw * qz + ux * qy - uy * qx + uz * qw
                    nw = uw * qw - ux * qx - uy * qy - uz * qz
                    inverse_norm = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
                    buf[o + j] += alive * dt * (vx + dvx)
                    buf[o + L + j] += alive * dt * (vy + dvy)
                    buf[o + 2 * L + j] += alive * dt * (vz + dvz)
                    buf[o + 3 * L + j] = qx + alive * (nx * inverse_norm - qx)
                    buf[o + 4 * L + j] = qy + alive * (ny * inverse_norm - qy)
                    buf[o + 5 * L + j] = qz + alive * (nz * inverse_norm - qz)
                    buf[o + 6 * L + j] = qw + alive * (nw * inverse_norm - qw)
                    buf[o + 7 * L + j] = vx + alive * dvx
                    buf[o + 8 * L + j] = vy + alive * dvy
                    buf[o + 9 * L + j] = vz + alive * dvz
                    buf[o + 10 * L + j] = wx + alive * dwx
                    buf[o + 11 * L + j] = wy + alive * dwy
                    buf[o + 12 * L + j] = wz + alive * dwz

    return integrate


_integrate_motor, _integrate_direction = _integrator(False), _integrator(True)


@_jit
def _pack(state, alive, buf):
    """Drone m's state and alive flag into lane m % LANES of block m // LANES; padding lanes level at the origin,
    not alive."""
    for m in range(buf.shape[0] // _ROWS):
        o, j = m // LANES * _ROWS * LANES, m % LANES
        present = m < state.shape[0]
        for k in range(13):
            buf[o + k * LANES + j] = state[m, k] if present else (1.0 if k == 6 else 0.0)
        buf[o + _ALIVE * LANES + j] = 1.0 if present and alive[m] else 0.0


@_jit
def _unpack(buf, first, out):
    """Rows ``first`` to ``first + out.shape[1]`` of every drone's lane into ``out`` (M, count)."""
    for m in range(out.shape[0]):
        o, j = m // LANES * _ROWS * LANES, m % LANES
        for k in range(out.shape[1]):
            out[m, k] = buf[o + (first + k) * LANES + j]


@_jit
def _pack_motor(state, alive, rotor_thrust, wind, drag, allocation, buf):
    """The work buffer of :func:`advance_motor`: states, body wrenches at the control step's start, alive flags."""
    _pack(state, alive, buf)
    for m in range(state.shape[0]):
        s, f = state[m], rotor_thrust[m]
        r = _rotation(s[3], s[4], s[5], s[6])
        wrench = _body_wrench(s, r, f[0], f[1], f[2], f[3], wind[m], drag, allocation)
        o, j = m // LANES * _ROWS * LANES, m % LANES
        for k in range(6):
            buf[o + (_WRENCH + k) * LANES + j] = wrench[k]


@_jit
def _pack_direction(state, alive, force, attitude, wind, buf):
    """The work buffer of :func:`advance_direction`: states, the outer loop's force and attitude, wind, alive."""
    _pack(state, alive, buf)
    for m in range(state.shape[0]):
        o, j = m // LANES * _ROWS * LANES, m % LANES
        for k in range(3):
            buf[o + (_FORCE + k) * LANES + j] = force[m, k]
            buf[o + (_WIND + k) * LANES + j] = wind[m, k]
        for k in range(9):
            buf[o + (_ATTITUDE + k) * LANES + j] = attitude[m, k // 3, k % 3]


_NO_TUPLE = (0.0,) * 16


_CONSTANTS: dict[tuple, tuple[tuple[float, ...], ...]] = {}


def _constants(*arrays: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """The arrays as tuples of floats (the kernel's fixed-size constants), kept by their shapes and values."""
    key = tuple((np.shape(array), np.asarray(array, dtype=float).tobytes()) for array in arrays)
    if key not in _CONSTANTS:
        _CONSTANTS[key] = tuple(tuple(float(v) for v in np.ravel(array)) for array in arrays)
    return _CONSTANTS[key]


def advance_motor(state, alive, rotor_thrust, wind, substeps, dt, mass, inertia, gravity, drag, allocation) -> None:
    """
    One control step of rotor commands for every alive drone: thrusts and drag held over the ``substeps``.

    :param state: (M, 13) per drone position, xyzw quaternion, velocity, angular velocity; updated in place
    :param alive: (M,) which drones fly (the others are not moved)
    :param rotor_thrust: (M, 4) rotor thrusts, N
    :param wind: (M, 3) wind velocity, m/s
    """
    buf = np.empty(-(-len(state) // LANES) * _ROWS * LANES)
    _pack_motor(state, alive, rotor_thrust, wind, drag, allocation, buf)
    ix, iy, iz = inertia
    _integrate_motor(buf, substeps, dt, mass, ix, iy, iz, gravity, drag, _NO_TUPLE, _NO_TUPLE, _NO_TUPLE[:6], 0.0)
    _unpack(buf, 0, state)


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
) -> None:
    """
    One control step of the direction action model: the attitude loop of
    :meth:`quad_envs.controllers.VelocityController.rotor_thrusts` and the body wrench at every substep.

    :param force: (M, 3) the outer loop's desired force (world frame), N
    :param attitude: (M, 3, 3) the outer loop's desired attitude
    :param mixer: (4, 4) from [thrust, torques] to rotor thrusts (``allocation_inverse.T``)
    :param torque_gains: (2, 3) attitude and rate gains times the inertia
    :param rotor_thrust: (M, 4) out: the last substep's rotor thrusts, N (0 for drones that do not fly)
    """
    buf = np.empty(-(-len(state) // LANES) * _ROWS * LANES)
    _pack_direction(state, alive, force, attitude, wind, buf)
    ix, iy, iz = inertia
    a, x, g = _constants(allocation, mixer, torque_gains)
    _integrate_direction(buf, substeps, dt, mass, ix, iy, iz, gravity, drag, a, x, g, max_thrust)
    _unpack(buf, _STATE, state)
    _unpack(buf, _ROTOR, rotor_thrust)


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
        self.inertia = tuple(float(value) for value in model.inertia)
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
