"""The README's first command: ``python -m sb3_multicritic`` trains, saves, and replays to a GIF and a plot."""

import imageio.v2 as imageio
import matplotlib.image
import numpy as np

from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.__main__ import main


def test_main_trains_saves_and_replays(tmp_path):
    main(["--timesteps", "512", "--n-envs", "1", "--n-drones", "2", "--output", str(tmp_path)])
    model = MultiCriticPPO.load(tmp_path / "model.zip")
    assert model.n_critics == 2 and model.critic == "multi" and model.num_timesteps >= 512
    frames = imageio.mimread(tmp_path / "replay.gif")
    assert len(frames) >= 2 and frames[0].shape[:2] == (240, 320)
    assert np.asarray(frames[0])[..., :3].std() > 5  # not blank
    plot = matplotlib.image.imread(tmp_path / "trajectories.png")
    assert plot.shape[0] > 100 and plot[..., :3].std() > 0.01
