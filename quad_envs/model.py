"""The quadrotor: a Crazyflie-2.x-class X-frame, its rotor mixer and its known values."""

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class QuadrotorModel:
    """
    Rigid-body and rotor constants of a Crazyflie-2.x-class quadrotor (X configuration).

    Rotors, seen from above, body x forward and y left: 0 front-right, 1 back-right, 2 back-left, 3 front-left.
    Rotors 0 and 2 spin counter-clockwise (their reaction torque turns the body clockwise, -z), rotors 1 and 3
    clockwise (+z). Rotor i gives thrust ``kf w_i^2`` along body z and reaction torque ``km w_i^2`` about it.

    :param mass: kg
    :param arm: distance from the centre to each rotor, m
    :param inertia: principal moments (Ixx, Iyy, Izz), kg m^2
    :param kf: thrust coefficient, N / RPM^2
    :param km: torque coefficient, N m / RPM^2
    :param thrust_to_weight: maximal total thrust over weight
    :param gravity: m / s^2
    :param collision_radius: radius of the sphere Bullet uses for contacts, m
    """

    mass: float = 0.027
    arm: float = 0.0397
    inertia: tuple[float, float, float] = (1.4e-5, 1.4e-5, 2.17e-5)
    kf: float = 3.16e-10
    km: float = 7.94e-12
    thrust_to_weight: float = 2.25
    gravity: float = 9.81
    collision_radius: float = 0.06

    @property
    def weight(self) -> float:
        """m g, N."""
        return self.mass * self.gravity

    @property
    def max_rotor_thrust(self) -> float:
        """Thrust of one rotor at full speed, N."""
        return self.thrust_to_weight * self.weight / 4.0

    @property
    def hover_rpm(self) -> float:
        """Rotor speed at which the four rotors carry the weight (about 14,470 RPM)."""
        return float(np.sqrt(self.weight / (4.0 * self.kf)))

    @property
    def max_rpm(self) -> float:
        """Full rotor speed (about 21,700 RPM)."""
        return float(np.sqrt(self.max_rotor_thrust / self.kf))

    @property
    def hover_command(self) -> float:
        """The normalized rotor command in [-1, 1] that hovers (see :meth:`rotor_thrust`)."""
        return 2.0 / self.thrust_to_weight - 1.0

    @cached_property
    def rotor_xy(self) -> np.ndarray:
        """Rotor positions in the body frame, shape (4, 2)."""
        return self.arm / np.sqrt(2.0) * np.array([[1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]])

    @cached_property
    def allocation(self) -> np.ndarray:
        """(4, 4) matrix from rotor thrusts to [collective thrust, roll, pitch, yaw torque]."""
        spin = np.array([-1.0, 1.0, -1.0, 1.0])
        return np.stack([np.ones(4), self.rotor_xy[:, 1], -self.rotor_xy[:, 0], self.km / self.kf * spin])

    @cached_property
    def allocation_inverse(self) -> np.ndarray:
        """Inverse of :attr:`allocation`: from thrust and torques to rotor thrusts."""
        return np.linalg.inv(self.allocation)

    def rotor_thrust(self, command: np.ndarray) -> np.ndarray:
        """
        Rotor thrusts of normalized commands: -1 is off, +1 is full thrust, linear in thrust in between.

        :param command: (..., 4) in [-1, 1] (clipped)
        :return: (..., 4) thrusts in N
        """
        return (np.minimum(np.maximum(command, -1.0), 1.0) + 1.0) * (0.5 * self.max_rotor_thrust)

    def rpm(self, rotor_thrust: np.ndarray) -> np.ndarray:
        """Rotor speeds (RPM) that give ``rotor_thrust`` (N)."""
        return np.sqrt(np.maximum(rotor_thrust, 0.0) / self.kf)  # also, in one pass, task_kernels.rotor_speed

    def wrench(self, rotor_thrust: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Collective thrust and body torques of rotor thrusts.

        :param rotor_thrust: (n, 4) in N
        :return: thrust (n,) along body z, N, and torques (n, 3) about body x, y, z, N m
        """
        wrench = rotor_thrust @ self.allocation.T
        return wrench[:, 0], wrench[:, 1:]
