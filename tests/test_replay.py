"""Replay of a saved zip, headless: a GIF and a trajectory PNG that the test opens and checks."""

import imageio.v2 as imageio
import matplotlib.image
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from quad_envs import MultiQuadNavEnv
from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.replay import main
from sb3_multicritic.tools.run_folders import load_model


@pytest.fixture(scope="module")
def model_zip(tmp_path_factory):
    env = make_vec_env(MultiQuadNavEnv, n_envs=1, env_kwargs=dict(n_drones=2, episode_seconds=2.0))
    path = tmp_path_factory.mktemp("model") / "nav2.zip"
    MultiCriticPPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0).learn(32).save(path)
    return path


def test_replay_writes_a_gif_and_a_png(model_zip, tmp_path):
    gif, png = tmp_path / "replay.gif", tmp_path / "paths.png"
    main(
        [
            str(model_zip),
            "--env",
            "quad_envs/MultiQuadNav-v0",
            "--env-kwargs",
            "n_drones:2",
            "episode_seconds:2.0",
            "--gif",
            str(gif),
            "--png",
            str(png),
        ]
    )
    frames = imageio.mimread(gif)
    assert 2 <= len(frames) <= 31  # one frame in two of at most 60 steps, plus the first
    assert frames[0].shape[:2] == (480, 480) and np.asarray(frames[-1])[..., :3].std() > 5
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 100 and image[..., :3].std() > 0.01


def _marks(frame: np.ndarray, color: str) -> list[int]:
    """Pixel counts of the separate marks of ``color`` (within a small tolerance) in an RGB frame, largest first."""
    from matplotlib.colors import to_rgb
    from scipy import ndimage

    close = np.abs(frame[..., :3].astype(int) - np.array(to_rgb(color)) * 255).max(axis=-1) <= 12
    labels, count = ndimage.label(close)
    return sorted(np.bincount(labels.ravel())[1:].tolist(), reverse=True)


def test_replay_frames_show_each_drone_and_its_target_in_its_own_colour(model_zip, tmp_path):
    """Found by colour in the first frame: each drone's disc and its target (ring and cross) as separate marks of a
    visible size; collisions in red; a drone leaves a trail as it flies."""
    from matplotlib.colors import to_hex, to_rgb

    from sb3_multicritic.plots import COLLISION_COLOR, DRONE_COLORS, flight_frames

    starts = np.array([[-0.8, 0.0, 1.0], [0.8, 0.0, 1.0], [0.0, 0.8, 1.0]])
    targets = np.array([[0.8, 0.0, 1.0], [-0.8, 0.0, 1.0], [0.0, -0.8, 1.0]])
    path = np.linspace(starts, targets, 31)  # (31, 3, 3): drones 0 and 1 meet in the middle
    frames = flight_frames(path, targets=targets, collisions=[(15, 0, 1)], arena=(1.2, 3.0), frame_every=5)
    assert len(frames) == 7 and frames[0].shape == (480, 480, 3) and frames[0].dtype == np.uint8
    for i in range(3):
        marks = _marks(frames[0], DRONE_COLORS[i])
        assert len([m for m in marks if m >= 40]) >= 2, (i, marks[:4])  # the disc and the target, apart
        assert marks[0] >= 150  # a disc of several pixels across
    assert not _marks(frames[0], COLLISION_COLOR) and sum(_marks(frames[-1], COLLISION_COLOR)) >= 100
    trail = to_hex(0.6 * np.array(to_rgb(DRONE_COLORS[2])) + 0.4)  # drawn at alpha 0.6 on white
    assert max(_marks(frames[2], trail)) >= 100 and max(_marks(frames[0], trail), default=0) < 20  # edges only


def test_replay_errors_name_the_file_and_what_is_expected(model_zip, tmp_path):
    with pytest.raises(FileNotFoundError, match="No model file at .*missing.zip"):
        load_model(tmp_path / "missing.zip")
    (tmp_path / "notes.zip").write_text("not a zip")
    with pytest.raises(ValueError, match="notes.zip is not a model zip"):
        load_model(tmp_path / "notes.zip")
    with pytest.raises(ValueError, match=r"nav2.zip was trained for observations Box.*\(30,\).*but quad_envs/MultiQuadNav-v0"):
        main([str(model_zip), "--env", "quad_envs/MultiQuadNav-v0", "--env-kwargs", "n_drones:3"])
    with pytest.raises(ValueError, match="--env-kwargs expects key:value pairs"):
        main([str(model_zip), "--env", "quad_envs/MultiQuadNav-v0", "--env-kwargs", "n_drones"])


def test_replay_writes_an_mp4(model_zip, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    video = tmp_path / "replay.mp4"
    main(
        [
            str(model_zip),
            "--env",
            "quad_envs/MultiQuadNav-v0",
            "--env-kwargs",
            "n_drones:2",
            "episode_seconds:1.0",
            "--video",
            str(video),
        ]
    )
    frames = imageio.mimread(video)
    assert len(frames) >= 2 and np.asarray(frames[0]).shape[:2] == (480, 480)
