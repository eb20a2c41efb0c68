"""Plots from progress.csv logs: the numbers behind them and the PNGs."""

import csv

import matplotlib.image
import numpy as np
import pytest

from sb3_multicritic.plots import load_progress, main, mean_curve, per_agent_rewards


def _write(path, steps, rewards, per_agent):
    path.mkdir(parents=True, exist_ok=True)
    with (path / "progress.csv").open("w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(
            ["time/total_timesteps", "rollout/aggregated_reward", "rollout/ep_rew_0_mean", "rollout/ep_rew_1_mean"]
        )
        for step, reward, (a, b) in zip(steps, rewards, per_agent):
            writer.writerow([step, reward, a, b])


def test_mean_curve_is_the_mean_over_seeds(tmp_path):
    _write(tmp_path / "a", [0, 100, 200], [0.0, 1.0, 2.0], [(0, 0)] * 3)
    _write(tmp_path / "b", [0, 100, 200], [2.0, 3.0, 6.0], [(0, 0)] * 3)
    steps, mean, std = mean_curve(
        [load_progress(tmp_path / "a"), load_progress(tmp_path / "b")], "rollout/aggregated_reward", 3
    )
    np.testing.assert_allclose(steps, [0, 100, 200])
    np.testing.assert_allclose(mean, [1.0, 2.0, 4.0])
    np.testing.assert_allclose(std, [1.0, 1.0, 2.0])
    with pytest.raises(KeyError, match="no 'rollout/similarity' column"):
        mean_curve([load_progress(tmp_path / "a")], "rollout/similarity")


def test_cli_writes_curves_and_radar(tmp_path):
    _write(tmp_path / "a", [0, 100, 200], [0.0, 1.0, 2.0], [(1, 5), (2, 4), (3, 3)])
    _write(tmp_path / "b", [0, 100, 200], [1.0, 1.5, 2.5], [(1, 6), (2, 5), (4, 3)])
    np.testing.assert_array_equal(per_agent_rewards(load_progress(tmp_path / "a")), [[1, 5], [2, 4], [3, 3]])
    main(["curves", "--run", f"multi={tmp_path / 'a'},{tmp_path / 'b'}", "--out", str(tmp_path / "curves.png")])
    main(["radar", str(tmp_path / "a" / "progress.csv"), "--out", str(tmp_path / "radar.png")])
    for name in ("curves.png", "radar.png"):
        image = matplotlib.image.imread(tmp_path / name)
        assert image.shape[0] > 200 and image[..., :3].std() > 0.01
    with pytest.raises(FileNotFoundError, match="No progress.csv at"):
        load_progress(tmp_path / "missing")
