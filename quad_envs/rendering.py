"""Trajectory plots of recorded flights: paths coloured by speed, targets and collisions."""

from pathlib import Path

import numpy as np


def plot_trajectories(
    positions: np.ndarray,
    path: str | Path,
    targets: np.ndarray | None = None,
    collisions: list[tuple[int, int, int]] | None = None,
    control_hz: float = 30.0,
    title: str | None = None,
) -> Path:
    """
    Draw recorded drone paths to a PNG: top view (x, y) coloured by speed, and altitude over time.

    :param positions: (T, n, 3) positions of n drones over T steps (NaN where a drone is absent)
    :param path: the PNG file to write
    :param targets: (n, 3) targets, drawn as crosses
    :param collisions: (step, i, j) triples, drawn as red circles at drone i's position
    :param control_hz: steps per second, for the speed and the time axis
    :param title: figure title
    :return: the path written
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[0] < 2:
        raise ValueError(f"positions must have shape (T >= 2, n, 3), got {positions.shape}")
    steps, n_drones, _ = positions.shape
    speed = np.linalg.norm(np.diff(positions, axis=0), axis=2) * control_hz  # (T - 1, n)
    finite_speed = speed[np.isfinite(speed)]
    vmax = float(finite_speed.max()) if finite_speed.size else 1.0

    fig, (top, side) = plt.subplots(1, 2, figsize=(11, 4.8), gridspec_kw=dict(width_ratios=[1.2, 1]))
    norm = plt.Normalize(0.0, max(vmax, 1e-6))
    for i in range(n_drones):
        segments = np.stack([positions[:-1, i, :2], positions[1:, i, :2]], axis=1)
        keep = np.isfinite(segments).all(axis=(1, 2))
        lines = LineCollection(segments[keep], cmap="viridis", norm=norm, linewidths=2)
        lines.set_array(speed[keep, i])
        top.add_collection(lines)
        first = np.flatnonzero(np.isfinite(positions[:, i, 0]))
        if first.size:
            top.plot(*positions[first[0], i, :2], "o", color="k", markersize=4)
        side.plot(np.arange(steps) / control_hz, positions[:, i, 2], linewidth=1.2, label=f"drone {i}")
    if targets is not None:
        top.plot(targets[:, 0], targets[:, 1], "x", color="tab:red", markersize=8, label="targets")
    for step, i, _j in collisions or []:
        top.plot(*positions[step, i, :2], "o", markersize=14, markerfacecolor="none", markeredgecolor="red")
    fig.colorbar(lines, ax=top, label="speed (m/s)")  # type: ignore[possibly-undefined]
    finite = positions[np.isfinite(positions).all(axis=2)]
    pad = 0.2
    top.set_xlim(finite[:, 0].min() - pad, finite[:, 0].max() + pad)
    top.set_ylim(finite[:, 1].min() - pad, finite[:, 1].max() + pad)
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("paths (start: dot, target: cross)")
    side.set_xlabel("time (s)")
    side.set_ylabel("altitude (m)")
    if n_drones <= 8:
        side.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def save_figure(fig, path: str | Path) -> Path:
    """Lay out, write (creating the folder) and close a matplotlib figure; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
