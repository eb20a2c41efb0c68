"""The Bullet world of a fleet: one client, bodies created once and reset by moving them."""

import itertools

import numpy as np
import pybullet as p

from quad_envs.model import QuadrotorModel

#: Where removed (or not yet joined) drones wait, far outside any arena.
PARKING = np.array([0.0, 0.0, -1000.0])

_PALETTE = np.array(
    [[0.12, 0.47, 0.71], [1.0, 0.5, 0.05], [0.17, 0.63, 0.17], [0.84, 0.15, 0.16], [0.58, 0.4, 0.74],
     [0.55, 0.34, 0.29], [0.89, 0.47, 0.76], [0.5, 0.5, 0.5], [0.74, 0.74, 0.13], [0.09, 0.75, 0.81]]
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
            p.GEOM_BOX, halfExtents=[20.0, 20.0, 0.001], visualFramePosition=[0.0, 0.0, -0.001],
            rgbaColor=[0.85, 0.85, 0.85, 1.0], physicsClientId=cid,
        )
        self.ground = p.createMultiBody(0, plane, ground_visual, physicsClientId=cid)
        sphere = p.createCollisionShape(p.GEOM_SPHERE, radius=model.collision_radius, physicsClientId=cid)
        half = model.arm / np.sqrt(2.0) + 0.01
        self.bodies = []
        for i in range(n_drones):
            color = [*_PALETTE[i % len(_PALETTE)], 1.0]
            visual = p.createVisualShape(p.GEOM_BOX, halfExtents=[half, half, 0.008], rgbaColor=color, physicsClientId=cid)
            body = p.createMultiBody(model.mass, sphere, visual, (PARKING + [10.0 * i, 0.0, 0.0]).tolist(), physicsClientId=cid)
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

    def contacts(self) -> tuple[set[tuple[int, int]], set[int]]:
        """
        Bullet's contacts of the last step.

        :return: the drone pairs (i < j) in contact, and the drones touching the ground
        """
        pairs, grounded = set(), set()
        for contact in p.getContactPoints(physicsClientId=self.client):
            a, b = self._index.get(contact[1]), self._index.get(contact[2])
            if a is not None and b is not None:
                pairs.add((min(a, b), max(a, b)))
            elif a is not None or b is not None:
                grounded.add(a if a is not None else b)
        return pairs, grounded

    def close(self) -> None:
        """Disconnect the client."""
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None
