"""The Bullet world of a fleet: one client, bodies created once and reset by moving them."""

import itertools

import numpy as np
import pybullet as p

from quad_envs.controllers import rotation_matrices
from quad_envs.model import QuadrotorModel

#: Where removed (or not yet joined) drones wait, far outside any arena.
PARKING = np.array([0.0, 0.0, -1000.0])

_PALETTE = np.array(
    [
        [0.12, 0.47, 0.71],
        [1.0, 0.5, 0.05],
        [0.17, 0.63, 0.17],
        [0.84, 0.15, 0.16],
        [0.58, 0.4, 0.74],
        [0.55, 0.34, 0.29],
        [0.89, 0.47, 0.76],
        [0.5, 0.5, 0.5],
        [0.74, 0.74, 0.13],
        [0.09, 0.75, 0.81],
    ]
)


class BulletFleet:
    """
    ``n_drones`` rigid bodies in a PyBullet client with a ground plane, gravity and no artificial damping.

    External forces are cleared by Bullet after every ``stepSimulation``, so :meth:`apply` must be called
    before each physics substep. The hot path uses positional pybullet arguments (keywords are slower).

    :param n_drones: number of bodies
    :param model: the quadrotor model (mass, inertia, collision radius)
    :param physics_hz: Bullet's step rate
    :param gui: connect to the GUI instead of DIRECT
    """

    def __init__(self, n_drones: int, model: QuadrotorModel, physics_hz: int, gui: bool = False):
        self.n_drones = n_drones
        self.model = model
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        cid = self.client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, -model.gravity, physicsClientId=cid)
        p.setTimeStep(1.0 / physics_hz, physicsClientId=cid)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        # A thin box draws the ground (Bullet has no default visual for planes).
        ground_visual = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[20.0, 20.0, 0.001],
            visualFramePosition=[0.0, 0.0, -0.001],
            rgbaColor=[0.85, 0.85, 0.85, 1.0],
            physicsClientId=cid,
        )
        self.ground = p.createMultiBody(0, plane, ground_visual, physicsClientId=cid)
        sphere = p.createCollisionShape(p.GEOM_SPHERE, radius=model.collision_radius, physicsClientId=cid)
        half = model.arm / np.sqrt(2.0) + 0.01
        self.bodies = []
        for i in range(n_drones):
            color = [*_PALETTE[i % len(_PALETTE)], 1.0]
            visual = p.createVisualShape(p.GEOM_BOX, halfExtents=[half, half, 0.008], rgbaColor=color, physicsClientId=cid)
            body = p.createMultiBody(
                model.mass, sphere, visual, (PARKING + [10.0 * i, 0.0, 0.0]).tolist(), physicsClientId=cid
            )
            p.changeDynamics(
                body, -1, linearDamping=0.0, angularDamping=0.0, localInertiaDiagonal=list(model.inertia), physicsClientId=cid
            )
            self.bodies.append(body)
        self._index = {body: i for i, body in enumerate(self.bodies)}

    def place(self, index: int, position: np.ndarray, quaternion: np.ndarray | None = None) -> None:
        """Move one body, at rest, to ``position`` (xyzw ``quaternion``, level by default)."""
        quaternion = (0.0, 0.0, 0.0, 1.0) if quaternion is None else tuple(quaternion)
        body = self.bodies[index]
        p.resetBasePositionAndOrientation(body, tuple(position), quaternion, physicsClientId=self.client)
        p.resetBaseVelocity(body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), physicsClientId=self.client)

    def park(self, index: int) -> None:
        """Move one body to its parking spot, at rest."""
        self.place(index, PARKING + [10.0 * index, 0.0, 0.0])

    def apply(self, active: list[int], forces: list, torques: list) -> None:
        """
        Apply one substep's body-frame force and torque (at the centre of mass) to the active bodies.

        :param active: indices of the bodies that fly
        :param forces: per body (all n) a body-frame force [x, y, z], N
        :param torques: per body (all n) a body-frame torque, N m
        """
        apply_force, apply_torque, cid = p.applyExternalForce, p.applyExternalTorque, self.client
        link, origin, bodies = p.LINK_FRAME, (0.0, 0.0, 0.0), self.bodies
        for i in active:
            apply_force(bodies[i], -1, forces[i], origin, link, cid)
            apply_torque(bodies[i], -1, torques[i], link, cid)

    def step(self) -> None:
        """One Bullet step."""
        p.stepSimulation(self.client)

    def states(self, active: list[int]) -> np.ndarray:
        """
        The states of the active bodies, one row of 13 per body: position, orientation (xyzw quaternion),
        linear and angular velocity (world frame). Inactive rows are zero with a unit quaternion.

        :param active: indices of the bodies to read
        :return: array of shape (n, 13)
        """
        get_pose, get_velocity, cid, bodies = p.getBasePositionAndOrientation, p.getBaseVelocity, self.client, self.bodies
        rows = []
        for i in active:
            rows += get_pose(bodies[i], cid)
            rows += get_velocity(bodies[i], cid)
        flat = np.fromiter(itertools.chain.from_iterable(rows), float, 13 * len(active)).reshape(-1, 13)
        if len(active) == self.n_drones:
            return flat
        state = np.zeros((self.n_drones, 13))
        state[:, 6] = 1.0
        state[active] = flat
        return state

    def contacts(self) -> set[tuple[int, int]]:
        """The drone pairs (i < j) in contact after the last step (Bullet's contact points)."""
        pairs = set()
        for contact in p.getContactPoints(physicsClientId=self.client):
            a, b = self._index.get(contact[1]), self._index.get(contact[2])
            if a is not None and b is not None:
                pairs.add((min(a, b), max(a, b)))
        return pairs

    def close(self) -> None:
        """Disconnect the client."""
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None


class BulletPhysics:
    """
    The Bullet backend of :class:`quad_envs.fleet_task.FleetTask` (one env): the body wrench of each drone applied in
    every physics substep and the state read back from Bullet.

    :param model: the quadrotor
    :param n_drones: drones in the world
    :param physics_hz: Bullet's step rate
    :param drag_coefficient: airspeed drag, kg/s
    :param gui: connect to the GUI instead of DIRECT
    """

    def __init__(self, model: QuadrotorModel, n_drones: int, physics_hz: int, drag_coefficient: float, gui: bool = False):
        self.model = model
        self.drag = float(drag_coefficient)
        self.fleet = BulletFleet(n_drones, model, physics_hz, gui=gui)

    def place(self, e: int, i: int, position: np.ndarray) -> None:
        self.fleet.place(i, position)

    def park(self, e: int, i: int) -> None:
        self.fleet.park(i)

    def place_fleets(self, envs: np.ndarray, starts: np.ndarray, present: np.ndarray) -> None:
        """At the start of an episode: the drones ``present`` (1, N) at rest at their ``starts`` (1, N, 3), the others
        parked."""
        for i, position in enumerate(starts[0]):
            self.fleet.place(i, position) if present[0, i] else self.fleet.park(i)

    def contact_pairs(self, e: int) -> set[tuple[int, int]]:
        return self.fleet.contacts()

    def body_wrench(self, state: np.ndarray, rotor_thrust: np.ndarray, wind: np.ndarray, rot: np.ndarray) -> tuple[list, list]:
        """
        Body-frame force (rotor thrust plus airspeed drag ``drag (wind - v)``) and torque per drone, (N, 3) each as
        lists for :meth:`BulletFleet.apply`.
        """
        thrust, torque = self.model.wrench(rotor_thrust)
        force = np.zeros((len(state), 3))
        force[:, 2] = thrust
        if self.drag > 0:
            aero = self.drag * (wind - state[:, 7:10])
            force += np.matmul(aero[:, None, :], rot)[:, 0]
        return force.tolist(), torque.tolist()

    def advance_motor(
        self, state: np.ndarray, alive: np.ndarray, rotor_thrust: np.ndarray, wind: np.ndarray, substeps: int
    ) -> None:
        """Rotor thrusts (1, N, 4) and drag held over ``substeps``; ``state`` (1, N, 13) read back from Bullet."""
        active = _indices(alive[0])
        forces, torques = self.body_wrench(state[0], rotor_thrust[0], wind[0], rotation_matrices(state[0, :, 3:7]))
        for _ in range(substeps):
            self.fleet.apply(active, forces, torques)
            self.fleet.step()
        state[0] = self.fleet.states(active)

    def advance_direction(
        self, state: np.ndarray, alive: np.ndarray, controller, wind: np.ndarray, substeps: int
    ) -> np.ndarray:
        """The attitude loop of the planned ``controller`` at every substep; returns the last rotor thrusts (1, N, 4)."""
        s, active = state[0], _indices(alive[0])
        for _ in range(substeps):
            rot = rotation_matrices(s[:, 3:7])
            rotor = controller.rotor_thrusts(rot, s[:, 10:13]) * alive[0][:, None]
            forces, torques = self.body_wrench(s, rotor, wind[0], rot)
            self.fleet.apply(active, forces, torques)
            self.fleet.step()
            s = self.fleet.states(active)
        state[0] = s
        return rotor[None]

    def close(self) -> None:
        self.fleet.close()


def _indices(mask: np.ndarray) -> list[int]:
    """The indices where ``mask`` holds, as the list the hot path of :class:`BulletFleet` takes."""
    return list(range(len(mask))) if mask.all() else np.flatnonzero(mask).tolist()
