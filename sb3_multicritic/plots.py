"""Plots: from SB3's ``progress.csv`` logs learning curves over seeds, per-agent radar, similarity; recorded
flights' paths (:func:`plot_trajectories`) and their animation (:func:`flight_frames`).

python -m sb3_multicritic.plots curves --run multi=logs/a,logs/b --run single=logs/c \\
        --key rollout/aggregated_reward --out curves.png
python -m sb3_multicritic.plots radar logs/a/progress.csv --out radar.png
"""

import argparse
import csv
from pathlib import Path

import numpy as np

from sb3_multicritic.tools.cli import add_debug_flag, run_command

STEP_KEY = "time/total_timesteps"


def save_figure(fig, path: str | Path) -> Path:
    """Lay out, write (creating the folder) and close a matplotlib figure; returns the path. A PNG is written with a
    palette of 256 colours (about half the bytes of matplotlib's RGBA for these line plots, which committed reports
    keep many of)."""
    import io

    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".png":
        from PIL import Image

        buffer = io.BytesIO()
        fig.savefig(buffer, dpi=100, format="png")
        Image.open(buffer).convert("RGB").quantize(256).save(path, format="PNG", optimize=True)
    else:
        fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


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


#: One colour per drone (matplotlib's tab10, cycled); collisions are marked in pure red, which no drone has.
DRONE_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f")
COLLISION_COLOR = "#ff0000"


def flight_frames(
    positions: np.ndarray,
    targets: np.ndarray | None = None,
    collisions: list[tuple[int, int, int]] | None = None,
    control_hz: float = 30.0,
    arena: tuple[float, float] | None = None,
    safety_radius: float = 0.1,
    frame_every: int = 2,
    trail_seconds: float = 1.0,
    size: tuple[int, int] = (480, 480),
    title: str | None = None,
) -> list[np.ndarray]:
    """
    Frames of a recorded flight, drawn with matplotlib (headless): the arena from above, each drone a disc of its
    safety radius in its own colour (:data:`DRONE_COLORS`) with its altitude, a short trail and its target (a ring
    and a cross of the same colour), collisions as red rings from the step they happen, and the time.

    :param positions: (T, n, 3) positions of n drones over T steps (NaN where a drone is absent)
    :param targets: (n, 3) targets
    :param collisions: (step, i, j) triples: drones i and j collided at ``step``
    :param control_hz: steps per second (the time stamp)
    :param arena: (half width, height) of the arena in m, framed (default: the extent of the paths and targets)
    :param safety_radius: drawn radius of a drone, m (at least a few pixels)
    :param frame_every: one frame every ``frame_every`` steps (and the last step)
    :param trail_seconds: length of the trails
    :param size: (width, height) in pixels
    :return: the (height, width, 3) uint8 frames
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[0] < 1:
        raise ValueError(f"positions must have shape (T >= 1, n, 3), got {positions.shape}")
    steps, n_drones, _ = positions.shape
    if arena is not None:
        half = float(arena[0])
    else:
        points = positions[np.isfinite(positions).all(axis=2)][:, :2]
        points = np.concatenate([points, targets[:, :2]]) if targets is not None else points
        half = float(np.abs(points).max()) + 0.3 if points.size else 1.0
    dpi = 100
    fig = plt.figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    ax = fig.add_axes((0.08, 0.07, 0.88, 0.84))
    ax.set_xlim(-half - 0.1, half + 0.1)
    ax.set_ylim(-half - 0.1, half + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.add_patch(Rectangle((-half, -half), 2 * half, 2 * half, fill=False, edgecolor="black", linewidth=1.5))
    ax.set_title(title or "", fontsize=9)
    # a drone at least 6 pixels across, whatever the arena's size
    radius = max(safety_radius, 3.0 * (2 * half + 0.2) / (0.88 * size[0]))
    colors = [DRONE_COLORS[i % len(DRONE_COLORS)] for i in range(n_drones)]
    if targets is not None:
        for i in range(n_drones):
            ax.add_patch(Circle(targets[i, :2], 1.6 * radius, fill=False, edgecolor=colors[i], linewidth=2))
            ax.plot(*targets[i, :2], "+", color=colors[i], markersize=9, markeredgewidth=2)
    trails = [ax.plot([], [], "-", color=colors[i], linewidth=1.5, alpha=0.6)[0] for i in range(n_drones)]
    discs = [ax.add_patch(Circle((0.0, 0.0), radius, color=colors[i], zorder=3)) for i in range(n_drones)]
    labels = [ax.text(0.0, 0.0, "", fontsize=7, color=colors[i], zorder=4) for i in range(n_drones)]
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, fontsize=9, va="top")
    trail = max(1, int(round(trail_seconds * control_hz)))
    marked: set[int] = set()
    frames = []
    for t in sorted({*range(0, steps, max(1, frame_every)), steps - 1}):
        for step, i, j in collisions or []:
            if step <= t and step not in marked:
                marked.add(step)
                for k in (i, j):
                    point = positions[step, k, :2] if np.isfinite(positions[step, k]).all() else positions[step - 1, k, :2]
                    ax.add_patch(Circle(point, 2.2 * radius, fill=False, edgecolor=COLLISION_COLOR, linewidth=2.5, zorder=5))
        for i in range(n_drones):
            here = positions[t, i]
            past = positions[max(0, t - trail) : t + 1, i]
            trails[i].set_data(past[:, 0], past[:, 1])
            flying = bool(np.isfinite(here).all())
            discs[i].set_visible(flying)
            labels[i].set_visible(flying)
            if flying:
                discs[i].center = (here[0], here[1])
                labels[i].set_position((here[0] + 1.3 * radius, here[1] + 1.3 * radius))
                labels[i].set_text(f"{i}: {here[2]:.1f} m")
        clock.set_text(f"t = {t / control_hz:4.2f} s" + (f"   collisions: {len(marked)}" if marked else ""))
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    return frames


def load_progress(path: str | Path) -> dict[str, np.ndarray]:
    """
    The columns of an SB3 ``progress.csv`` (a folder holding one works too), as float arrays (NaN where empty).

    :raises FileNotFoundError: no such file
    """
    path = Path(path)
    path = path / "progress.csv" if path.is_dir() else path
    if not path.is_file():
        raise FileNotFoundError(f"No progress.csv at {path}")
    with path.open(newline="") as file:
        rows = list(csv.DictReader(file))
    columns = rows[0].keys() if rows else []
    return {key: np.array([float(row[key]) if row[key] not in ("", None) else np.nan for row in rows]) for key in columns}


def mean_curve(logs: list[dict[str, np.ndarray]], key: str, points: int = 100) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Mean and standard deviation over runs of ``key`` against the step count, on a common grid (linear interpolation).

    :raises KeyError: a run has no ``key`` column
    :return: steps, mean, std
    """
    for log in logs:
        if key not in log:
            raise KeyError(f"A run has no {key!r} column; it has {sorted(log)}")
    curves = [(log[STEP_KEY], log[key]) for log in logs]
    curves = [(steps[np.isfinite(values)], values[np.isfinite(values)]) for steps, values in curves]
    end = min(steps[-1] for steps, _ in curves)
    start = max(steps[0] for steps, _ in curves)
    grid = np.linspace(start, end, points)
    values = np.stack([np.interp(grid, steps, curve) for steps, curve in curves])
    return grid, values.mean(axis=0), values.std(axis=0)


def plot_learning_curves(runs: dict[str, list[str | Path]], key: str, path: str | Path, title: str | None = None) -> Path:
    """
    One line per label (the mean over its runs) with a band of one standard deviation.

    :param runs: label to the progress.csv files (or their folders) of its seeds
    :param key: the logged value to plot, e.g. ``rollout/aggregated_reward``, ``rollout/similarity``, ``rollout/ep_len_mean``
    """
    return _plot_curves({label: [load_progress(file) for file in files] for label, files in runs.items()}, key, path, title)


def _plot_curves(logs: dict[str, list[dict[str, np.ndarray]]], key: str, path: str | Path, title: str | None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, label_logs in logs.items():
        steps, mean, std = mean_curve(label_logs, key)
        ax.plot(steps, mean, label=f"{label} ({len(label_logs)} runs)")
        ax.fill_between(steps, mean - std, mean + std, alpha=0.25)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(key)
    ax.set_title(title or key)
    ax.legend()
    return save_figure(fig, path)


def plot_learning_curves_from_logs(
    runs: dict[str, list[list[dict[str, float]]]], key: str, path: str | Path, title: str | None = None
) -> Path | None:
    """
    Like :func:`plot_learning_curves`, from already loaded rows (label to runs to rows); None when no run logged ``key``.
    """
    logs = {
        label: [
            {name: np.array([row.get(name, np.nan) for row in rows]) for name in (STEP_KEY, key)} for rows in runs_ if rows
        ]
        for label, runs_ in runs.items()
    }
    logs = {label: [log for log in label_logs if np.isfinite(log[key]).any()] for label, label_logs in logs.items()}
    logs = {label: label_logs for label, label_logs in logs.items() if label_logs}
    if not logs:
        return None
    return _plot_curves(logs, key, path, title)


def per_agent_rewards(log: dict[str, np.ndarray]) -> np.ndarray:
    """The ``rollout/ep_rew_<i>_mean`` columns, (rows, k)."""
    k = 0
    while f"rollout/ep_rew_{k}_mean" in log:
        k += 1
    if k == 0:
        raise KeyError("No rollout/ep_rew_<i>_mean columns: was the run logged by MultiCriticPPO with a reward vector?")
    return np.stack([log[f"rollout/ep_rew_{i}_mean"] for i in range(k)], axis=1)


def plot_radar(early: np.ndarray, late: np.ndarray, path: str | Path, title: str = "per-agent reward") -> Path:
    """The paper's radar plot: each agent's mean episode reward early and late in training, on one polar axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(early)
    angles = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="polar")
    for values, label in ((early, "early"), (late, "late")):
        closed = np.append(values, values[0])
        ax.plot(np.append(angles, angles[0]), closed, label=label)
        ax.fill(np.append(angles, angles[0]), closed, alpha=0.2)
    ax.set_xticks(angles)
    ax.set_xticklabels([f"agent {i}" for i in range(k)])
    ax.set_title(title)
    ax.legend(loc="lower right")
    return save_figure(fig, path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    curves = commands.add_parser("curves", help="learning curves, mean and spread over seeds")
    curves.add_argument("--run", action="append", required=True, help="label=dir_or_csv[,dir_or_csv...]")
    curves.add_argument("--key", default="rollout/aggregated_reward")
    curves.add_argument("--out", type=Path, default=Path("curves.png"))
    radar = commands.add_parser("radar", help="per-agent rewards, first vs last logged row")
    radar.add_argument("progress", type=Path)
    radar.add_argument("--out", type=Path, default=Path("radar.png"))
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    if args.command == "curves":
        runs = {}
        for spec in args.run:
            label, _, files = spec.partition("=")
            if not files:
                raise SystemExit(f"--run expects label=dir[,dir...], got {spec!r}")
            runs[label] = files.split(",")
        print(plot_learning_curves(runs, args.key, args.out))
    else:
        rewards = per_agent_rewards(load_progress(args.progress))
        finite = rewards[np.isfinite(rewards).all(axis=1)]
        print(plot_radar(finite[0], finite[-1], args.out))


if __name__ == "__main__":
    run_command(main)
