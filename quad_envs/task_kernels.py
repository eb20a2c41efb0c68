"""
The compiled loops of the fleet task (:mod:`quad_envs.fleet_task`): observations, neighbours and the step's events,
over arrays of shape (E, N, ...), one pass over the drones instead of dozens of numpy calls. The Bullet env runs
them with E = 1, the batched env with its E.
"""

import math

import numpy as np

from quad_envs.jit import exact_inline, exact_jit
from quad_envs.jit import fast_jit as _jit


@exact_inline
def _clip1(value):
    """``value`` clipped to [-1, 1], NaN kept (as ``np.clip``)."""
    if value > 1.0:
        return 1.0
    if value < -1.0:
        return -1.0
    return value


@exact_jit  # exact arithmetic: equal to the numpy expressions in the docstring
def clipped_commands(action, motor, half_max_thrust, out):
    """
    The actions clipped to [-1, 1], in float64, into ``out`` (same shape): with ``motor`` the rotor thrusts of
    those commands, ``(clip(action) + 1) * half_max_thrust``
    (:meth:`~quad_envs.model.QuadrotorModel.rotor_thrust`), else the clipped commands themselves.

    :param action: (E, K) of any float type
    :return: the sum of the actions, finite when they all are (not conversely: an overflow)
    """
    total = 0.0
    for e in range(action.shape[0]):
        for k in range(action.shape[1]):
            value = np.float64(action[e, k])
            total += value
            value = 1.0 if value > 1.0 else (-1.0 if value < -1.0 else value)
            out[e, k] = (value + 1.0) * half_max_thrust if motor else value
    return total


@_jit
def own_observation(state, targets, alive, inverse_scale, rows, out):
    """
    Per drone of the envs ``rows`` its position, velocity, roll/pitch/yaw, angular rate and vector to its target,
    times ``inverse_scale`` and clipped, into ``out[k, :, :15]`` for env ``rows[k]`` (zeros for drones not alive).

    :param state: (E, N, 13)
    :param targets: (E, N, 3)
    :param alive: (E, N)
    :param inverse_scale: (15,)
    :param rows: (K,) env indices
    :param out: (K, N, D >= 15), float32
    """
    for k in range(len(rows)):
        e = rows[k]
        for i in range(state.shape[1]):
            o = out[k, i]
            if not alive[e, i]:
                for j in range(15):
                    o[j] = 0.0
                continue
            s, t, c = state[e, i], targets[e, i], inverse_scale
            x, y, z, w = s[3], s[4], s[5], s[6]
            sine_pitch = 2.0 * (w * y - z * x)
            sine_pitch = 1.0 if sine_pitch > 1.0 else (-1.0 if sine_pitch < -1.0 else sine_pitch)
            # written out value by value: a loop over a tuple of the 15 costs twice as much
            o[0], o[1], o[2] = _clip1(s[0] * c[0]), _clip1(s[1] * c[1]), _clip1(s[2] * c[2])
            o[3], o[4], o[5] = _clip1(s[7] * c[3]), _clip1(s[8] * c[4]), _clip1(s[9] * c[5])
            o[6] = _clip1(math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)) * c[6])
            o[7] = _clip1(math.asin(sine_pitch) * c[7])
            o[8] = _clip1(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)) * c[8])
            o[9], o[10], o[11] = _clip1(s[10] * c[9]), _clip1(s[11] * c[10]), _clip1(s[12] * c[11])
            o[12], o[13] = _clip1((t[0] - s[0]) * c[12]), _clip1((t[1] - s[1]) * c[13])
            o[14] = _clip1((t[2] - s[2]) * c[14])


@_jit
def neighbor_observation(state, alive, k, position_scale, velocity_scale, rows, out):
    """
    Per drone of the envs ``rows`` the positions and velocities relative to its ``k`` nearest alive other drones,
    nearest first (ties by index), over the scales and clipped, into ``out[r, :, 15:15 + 6 k]`` for env ``rows[r]``;
    an absent neighbour reads as ``position_scale`` away on every axis and at rest; drones not alive have zeros.

    :param state: (E, N, 13)
    :param alive: (E, N)
    :param rows: (K,) env indices
    :param out: (K, N, 15 + 6 k), float32
    """
    n = state.shape[1]
    distance = np.empty(n)
    for r in range(len(rows)):
        e = rows[r]
        for i in range(n):
            o = out[r, i]
            if not alive[e, i]:
                for j in range(15, 15 + 6 * k):
                    o[j] = 0.0
                continue
            si = state[e, i]
            for j in range(n):
                if j == i or not alive[e, j]:
                    distance[j] = np.inf
                else:
                    sj = state[e, j]
                    dx, dy, dz = sj[0] - si[0], sj[1] - si[1], sj[2] - si[2]
                    distance[j] = math.sqrt(dx * dx + dy * dy + dz * dz)
            for slot in range(k):
                best, best_distance = -1, np.inf
                for j in range(n):
                    if distance[j] < best_distance:
                        best, best_distance = j, distance[j]
                base = 15 + 6 * slot
                if best < 0:
                    for a in range(3):
                        o[base + a] = _clip1(1.0)
                        o[base + 3 + a] = 0.0
                    continue
                distance[best] = np.inf  # taken
                sj = state[e, best]
                for a in range(3):
                    o[base + a] = _clip1((sj[a] - si[a]) / position_scale)
                    o[base + 3 + a] = _clip1((sj[7 + a] - si[7 + a]) / velocity_scale)


@_jit
def step_events(
    state,
    targets,
    alive,
    pair_rows,
    pair_cols,
    collision_distance,
    contacts,
    arena_half_width,
    arena_height,
    lowest,
    distance,
    pair_distance,
    pair_collided,
    collided,
    crashed,
    tilt,
):
    """
    The events of a step: distances to the targets, between the drones of each pair and the collisions of alive
    pairs (closer than ``collision_distance``, or in contact); crashes (on the ground, out of the arena, flipped,
    non-finite state) of alive drones.

    :param contacts: (E, P) the pairs the physics has in contact (all False without contacts)
    :param lowest: the height below which a drone is on the ground, m
    :param distance: (E, N) out
    :param pair_distance: (E, P) out
    :param pair_collided: (E, P) out: both alive, and closer than ``collision_distance`` or in contact
    :param collided: (E, N) out: in a pair that collided
    :param crashed: (E, N) out
    :param tilt: (E, N) out: the angle between body z and world z, rad
    """
    for e in range(state.shape[0]):
        for i in range(state.shape[1]):
            s, t = state[e, i], targets[e, i]
            dx, dy, dz = t[0] - s[0], t[1] - s[1], t[2] - s[2]
            distance[e, i] = math.sqrt(dx * dx + dy * dy + dz * dz)
            cos_tilt = 1.0 - 2.0 * (s[3] * s[3] + s[4] * s[4])
            tilt[e, i] = math.acos(min(max(cos_tilt, -1.0), 1.0))
            finite = True
            for j in range(13):
                finite = finite and math.isfinite(s[j])
            inside = max(abs(s[0]), abs(s[1])) <= arena_half_width and s[2] <= arena_height
            flying = s[2] >= lowest and cos_tilt >= 0.0
            crashed[e, i] = alive[e, i] and not (inside and flying and finite)
            collided[e, i] = False
        for p in range(len(pair_rows)):
            i, j = pair_rows[p], pair_cols[p]
            a, b = state[e, i], state[e, j]
            dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
            pair_distance[e, p] = math.sqrt(dx * dx + dy * dy + dz * dz)
            pair_collided[e, p] = alive[e, i] and alive[e, j] and (pair_distance[e, p] < collision_distance or contacts[e, p])
            if pair_collided[e, p]:
                collided[e, i] = collided[e, j] = True


@_jit
def step_outcome(alive, distance, collided, crashed, target_radius, had_event, is_success):
    """
    Per env what a step's events make of the episode, in one pass over the drones.

    :param had_event: (E,) out: some drone collided or crashed
    :param is_success: (E,) out: some drone alive, every alive one closer to its target than ``target_radius``, none
        collided
    """
    for e in range(alive.shape[0]):
        success, event, flying = True, False, False
        for i in range(alive.shape[1]):
            at_target = alive[e, i] and distance[e, i] < target_radius
            flying = flying or alive[e, i]
            success = success and (at_target or not alive[e, i]) and not collided[e, i]
            event = event or collided[e, i] or crashed[e, i]
        had_event[e], is_success[e] = event, success and flying


@exact_inline  # exact arithmetic, as numpy's
def rotor_speed(thrust, kf):
    """The rotor speed that gives ``thrust``: ``np.sqrt(np.maximum(thrust, 0.0) / kf)`` (NaN kept, -0.0 to 0.0)."""
    return math.sqrt((thrust if not thrust <= 0.0 else 0.0) / kf)


@exact_jit  # exact arithmetic: copies, a comparison and the rotor speeds
def state_rows(rows, state, alive, distance, rotor_thrust, wind, target_radius, kf, out):
    """
    The info's state arrays at the envs ``rows``, in one pass into the rows ``rows`` of the arrays of ``out`` (the
    others untouched): ``alive`` (E, N), ``distance_to_target`` (E, N), ``at_target`` (E, N), ``positions``
    (E, N, 3), ``rotor_rpm`` (E, N, 4) (:func:`rotor_speed`) and ``wind`` (E, N, 3).
    """
    out_alive, out_distance, out_at_target, out_positions, out_rpm, out_wind = out
    for e in rows:
        for i in range(state.shape[1]):
            out_alive[e, i] = alive[e, i]
            out_distance[e, i] = distance[e, i]
            out_at_target[e, i] = alive[e, i] and distance[e, i] < target_radius
            for a in range(3):
                out_positions[e, i, a] = state[e, i, a]
                out_wind[e, i, a] = wind[e, i, a]
            for r in range(4):
                out_rpm[e, i, r] = rotor_speed(rotor_thrust[e, i, r], kf)


@exact_jit  # exact arithmetic: the points equal numpy's rng.uniform(low, high)
def separated_points(uniforms, n, low, high, separation, attempts, out):
    """
    Sets of ``n`` points uniform in the box [low, high] and at least ``separation`` apart into ``out`` (sets, n, 3),
    one set after the other, from a stream of uniform draws in [0, 1) (``Generator.random``), three per candidate,
    mapped as ``rng.uniform(low, high)`` maps them: each point is the first candidate at least ``separation`` from
    the points of its set before it, up to ``attempts`` candidates per point.

    :return: the number of draws used; -1 when ``uniforms`` ran out first, -2 when a point found no place
    """
    used = 0
    for points in out:
        for i in range(n):
            placed = False
            for _ in range(attempts):
                if used + 3 > len(uniforms):
                    return -1
                x = low[0] + (high[0] - low[0]) * uniforms[used]
                y = low[1] + (high[1] - low[1]) * uniforms[used + 1]
                z = low[2] + (high[2] - low[2]) * uniforms[used + 2]
                used += 3
                nearest = np.inf
                for j in range(i):
                    nearest = min(nearest, (points[j, 0] - x) ** 2 + (points[j, 1] - y) ** 2 + (points[j, 2] - z) ** 2)
                if i == 0 or math.sqrt(nearest) >= separation:
                    points[i, 0], points[i, 1], points[i, 2] = x, y, z
                    placed = True
                    break
            if not placed:
                return -2
    return used


#: The reward terms of the navigation task, in the order of :func:`navigation_rewards`' ``terms``.
NAVIGATION_TERMS = ("progress", "target", "proximity", "collision", "crash", "attitude")


@_jit
def navigation_rewards(
    state,
    alive,
    previous_distance,
    distance,
    pair_rows,
    pair_cols,
    pair_distance,
    collided,
    crashed,
    tilt,
    target_radius,
    collision_distance,
    proximity_margin,
    proximity_penalty,
    proximity_horizon,
    collision_penalty,
    terms,
    rewards,
):
    """
    The navigation task's reward terms (see :class:`quad_envs.MultiQuadNavEnv`) of every alive drone, zero for
    the others, and their sum.

    :param terms: (6, E, N) out, in the order of :data:`NAVIGATION_TERMS`
    :param rewards: (E, N) float32 out, the sum of the terms
    """
    n_envs, n = alive.shape
    for e in range(n_envs):
        for i in range(n):
            terms[2, e, i] = 0.0
        if proximity_penalty > 0.0:
            for p in range(len(pair_rows)):
                a, b = pair_rows[p], pair_cols[p]
                if not (alive[e, a] and alive[e, b]):
                    continue
                gap = pair_distance[e, p]
                if proximity_horizon > 0.0:  # the closest approach ahead if both kept their velocities
                    sa, sb = state[e, a], state[e, b]
                    ox, oy, oz = sb[0] - sa[0], sb[1] - sa[1], sb[2] - sa[2]
                    cx, cy, cz = sb[7] - sa[7], sb[8] - sa[8], sb[9] - sa[9]
                    speed_squared = cx * cx + cy * cy + cz * cz
                    when = -(ox * cx + oy * cy + oz * cz) / (speed_squared if speed_squared > 0.0 else 1.0)
                    when = min(max(when, 0.0), proximity_horizon)
                    ox, oy, oz = ox + cx * when, oy + cy * when, oz + cz * when
                    gap = math.sqrt(ox * ox + oy * oy + oz * oz)
                depth = min(max(1.0 - (gap - collision_distance) / proximity_margin, 0.0), 1.0)
                terms[2, e, a] += depth
                terms[2, e, b] += depth
        for i in range(n):
            if not alive[e, i]:
                for k in range(6):
                    terms[k, e, i] = 0.0
                rewards[e, i] = 0.0
                continue
            terms[0, e, i] = 10.0 * (previous_distance[e, i] - distance[e, i])
            terms[1, e, i] = 1.0 if distance[e, i] < target_radius else 0.0
            terms[2, e, i] *= -proximity_penalty
            terms[3, e, i] = -collision_penalty if collided[e, i] else 0.0
            terms[4, e, i] = -10.0 if crashed[e, i] else 0.0
            terms[5, e, i] = -0.1 * tilt[e, i] * tilt[e, i]
            total = 0.0
            for k in range(6):
                total += terms[k, e, i]
            rewards[e, i] = total


@_jit
def reset_rows(envs, starts, targets, present, parked, state, alive, steps, distance, rotor_thrust, reference):
    """
    The episode-start state of the envs ``envs`` in place: each present drone (``present`` (E, N)) at rest and level
    at its start (the others parked, not alive), step 0, the distances to the targets, no rotor thrust, the
    controller's reference (``reference``, (E N, 3)) at the start.
    """
    n = state.shape[1]
    for e in envs:
        steps[e] = 0
        for i in range(n):
            for k in range(13):
                state[e, i, k] = parked[k]
            alive[e, i] = present[e, i]
            if present[e, i]:
                for k in range(3):
                    state[e, i, k] = starts[e, i, k]
            squared = 0.0
            for k in range(3):
                squared += (targets[e, i, k] - state[e, i, k]) ** 2
                reference[e * n + i, k] = state[e, i, k]
            distance[e, i] = math.sqrt(squared)
            for k in range(4):
                rotor_thrust[e, i, k] = 0.0
