"""Frames of the Bullet envs, headless: Bullet's TinyRenderer through a fixed camera."""

from collections.abc import Sequence

import numpy as np


def camera_frame(
    client: int,
    size: Sequence[int],
    eye: Sequence[float],
    look_at: Sequence[float],
    fov: float = 60.0,
    far: float = 50.0,
) -> np.ndarray:
    """
    The (height, width, 3) uint8 image of the Bullet client ``client`` seen from ``eye`` toward ``look_at`` (z up).

    :param size: (width, height) in pixels
    :param fov: vertical field of view, degrees
    :param far: far clipping distance, m
    """
    import pybullet as p

    width, height = int(size[0]), int(size[1])
    view = p.computeViewMatrix(list(eye), list(look_at), [0.0, 0.0, 1.0], physicsClientId=client)
    projection = p.computeProjectionMatrixFOV(fov, width / height, 0.05, far, physicsClientId=client)
    image = p.getCameraImage(width, height, view, projection, renderer=p.ER_TINY_RENDERER, physicsClientId=client)[2]
    return np.reshape(np.asarray(image, dtype=np.uint8), (height, width, 4))[:, :, :3]
