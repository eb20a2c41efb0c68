"""Target navigation with collision avoidance for a fleet of quadcopters: the Bullet env (the task is
:class:`~quad_envs.navigation_task.NavigationTask`, the scripted fleet :class:`~quad_envs.scripted.PotentialFieldPolicy`)."""


import numpy as np

from quad_envs.fleet_env import QuadFleetEnv
from quad_envs.navigation_task import NavigationTask


class MultiQuadNavEnv(QuadFleetEnv):
    """
    ## Description
    ``n_drones`` Crazyflie-class quadrotors (PyBullet, 240 Hz physics) must each fly to their own target
    without colliding. The collision distance d is ``2 safety_radius + collision_margin`` between centres
    (``collision_margin`` 0 by default: a margin for training only, so that the drones learn to keep clear of the
    task's own distance). Starts and targets are drawn per episode, at least ``d + proximity_margin + 0.1`` m
    apart (so that drones hovering at their targets are clear of each other's proximity zone). With
    probability ``swap_probability`` an episode's targets are the starts mirrored through the centre of the arena
    instead (every path passes the middle): a training distribution with more encounters.
    One joint action controls the fleet; each drone's reward is its own (the reward vector).

    ## Action Space
    ``Box(-1, 1, (n_drones * d,))``, drone i's slice is ``[i d, (i + 1) d)``.
    ``action_model="direction"`` (d = 3): a velocity command (times ``max_speed`` m/s) tracked by the onboard
    controller; zero holds position. ``"motor"`` (d = 4): rotor commands, -1 off, +1 full thrust.

    ## Observation Space
    ``Box(-1, 1, (15 n_drones,), float32)``: per drone its position, velocity, roll/pitch/yaw, angular rate and
    the vector to its target, each normalized by the arena size or a fixed scale and clipped. Removed or
    not-yet-joined drones have zero slots. With ``observe_neighbors=k`` each drone's slot also holds the relative
    positions (per axis, over 1 m) and velocities (over 2 m/s) of its ``k`` nearest other drones, nearest first
    (``(15 + 6 k) n_drones`` values; an absent neighbour, removed or beyond the other ``n_drones - 1``, reads as
    far away and at rest, so one ``k`` serves every fleet size).

    ## Rewards
    Per drone (each term also in ``info["reward_<term>"]``): ``progress`` 10 x the decrease of the distance to
    its target; ``target`` +1 per step within ``target_radius`` (0.15 m); ``proximity`` -``proximity_penalty``
    x the sum over the other drones of how far each has entered the drone's proximity zone (1 at the collision
    distance d, 0 at ``d + proximity_margin``), measured at the pair's closest
    approach within the next ``proximity_horizon`` seconds if both kept their velocities (0: the current
    distance); ``collision`` -``collision_penalty``
    (10); ``crash`` -10;
    ``attitude`` -0.1 tilt^2. The scalar reward is the sum over drones; the vector is ``info["reward_vector"]``.

    ## Episode End
    Terminated on a collision (sphere model: two drones closer than d; and/or Bullet
    contacts) or a crash (ground, out of the arena, flipped, non-finite state). With
    ``collision_mode="remove"`` the drones involved are removed instead (``info["alive"]``) and the episode
    terminates when none is left. Truncated after ``episode_seconds``. ``info["is_success"]`` at the end: every
    remaining drone at its target and no collision.

    ## Fleets that change
    Drones can join, leave and come back during an episode (all off by default). The first ``fixed_drones`` (1)
    are present from the start and always in service; the others are dynamic:

    * ``join_window=(lo, hi)`` (s): each dynamic drone joins at a time drawn per episode uniform in the window.
      (``join_steps`` instead fixes every drone's join step.)
    * ``hold_seconds`` (s): a drone that has been within ``target_radius`` of its target this long leaves the
      arena for the rest of the episode; it counts as at its target (``info["at_target"]``, ``is_success``).
    * ``absence_seconds=(lo, hi)`` (s): each dynamic drone goes out of service and comes back, in service for a
      time uniform in ``service_seconds`` ((8, 24) s), then absent for a time uniform in ``absence_seconds``, and
      again. The schedule runs on the env's clock (control steps since it was made, across episodes) and is drawn
      from ``absence_seed`` (0), so every env of a vector env has the same one: with absences longer than an
      episode, a drone's slot (and its critic) can be unused for whole rollouts. A drone that leaves mid-episode
      and comes back gets a new start, clear of the drones present, and a new target.

    A drone that is not present is parked out of the arena: zeros in its observation slot and reward, far away and
    at rest as a neighbour, never drawn, in no collision; ``info["alive"]`` says who is present. The episode ends at
    the time limit, on a collision with ``collision_mode="end"``, or when no drone is present and none will join
    before the time limit.

    ## Arguments
    ``n_drones`` (>= 1), ``action_model`` ("direction" | "motor"), ``physics_hz`` (240) and ``control_hz`` (30,
    a divisor of ``physics_hz``), ``episode_seconds`` (8), ``wind`` ("none" | "constant" | "gusts" |
    "turbulence") and ``wind_strength`` (m/s), ``drag_coefficient`` (kg/s, airspeed drag), ``collision_mode``
    ("end" | "remove"), ``collision_model`` ("sphere" | "bullet" | "both"), ``safety_radius`` (m),
    ``swap_probability`` (0), ``collision_margin`` (m, 0), ``proximity_margin`` (m, 0.2), ``proximity_penalty``
    (1.0; 0 turns the term off) and ``proximity_horizon`` (s, 0), ``collision_penalty`` (10, per drone in a
    collision), ``observe_neighbors``
    (0, any k >= 0), ``join_steps`` (per drone, the step it joins at; 0 = from the start), ``join_window``,
    ``fixed_drones``, ``hold_seconds``, ``absence_seconds``, ``service_seconds``, ``absence_seed`` (see above),
    ``arena_half_width`` (m, default 1 + 0.25 sqrt(n)), ``arena_height`` (m), ``max_speed`` (m/s),
    ``render_mode``, ``render_size``.

    ## Version History
    * v0: initial version
    """

    task_class = NavigationTask
    #: The arguments that shape training only (episodes that go on past a collision, more head-on encounters, a
    #: margin on the collision distance): an evaluation sets them to these values, so that it measures the task.
    evaluation_kwargs = dict(collision_mode="end", swap_probability=0.0, collision_margin=0.0)

    def scripted_action(self) -> np.ndarray:
        """
        The action :class:`~quad_envs.scripted.PotentialFieldPolicy` (default settings) takes in the current state:
        the expert of :class:`~sb3_multicritic.common.callbacks.BehaviorCloningCallback`, reachable through
        ``VecEnv.env_method``.
        """
        return self.task.scripted_actions()[0].astype(np.float32)
