"""The README's first command: ``python -m sb3_multicritic`` trains, saves, and replays to a GIF and a plot."""

import os
import shutil
import signal
import subprocess
import sys
import time

import imageio.v2 as imageio
import matplotlib.image
import numpy as np
import pytest
import torch as th
from stop_signals import signal_once_logged

from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.__main__ import main


def test_main_trains_saves_and_replays(tmp_path):
    main(["--timesteps", "512", "--n-envs", "1", "--n-drones", "2", "--expert-steps", "128", "--output", str(tmp_path)])
    model = MultiCriticPPO.load(tmp_path / "model.zip")
    assert model.n_critics == 2 and model.critic == "multi" and model.num_timesteps >= 512
    frames = imageio.mimread(tmp_path / "replay.gif")
    assert len(frames) >= 2 and frames[0].shape[:2] == (480, 480)
    assert np.asarray(frames[0])[..., :3].std() > 5  # not blank
    for name in ("trajectories.png", "learning_curve.png"):
        plot = matplotlib.image.imread(tmp_path / name)
        assert plot.shape[0] > 100 and plot[..., :3].std() > 0.01
    assert (
        model.n_steps == 512 and model.gamma == 0.99 and model.policy.shared_actor
    )  # the shipped zoo_configs/mcppo.yml entry
    assert model.policy.log_std.detach().numpy() == pytest.approx(-1.0, abs=0.05)  # the entry's warm start, then 512 PPO steps
    assert not (tmp_path / "checkpoint.zip").exists()


def test_a_complete_output_is_kept_by_a_rerun_and_retrained_only_with_force(tmp_path, capsys):
    arguments = ["--timesteps", "256", "--n-envs", "1", "--n-drones", "2", "--expert-steps", "64", "--output", str(tmp_path)]
    main(arguments)
    written = (tmp_path / "model.zip").stat().st_mtime_ns
    (tmp_path / "replay.gif").unlink()  # as if killed during the replay
    capsys.readouterr()
    main(arguments)
    assert "is complete for these settings: kept (--force retrains)" in " ".join(capsys.readouterr().out.split())  # rich wraps
    assert (tmp_path / "model.zip").stat().st_mtime_ns == written and (tmp_path / "replay.gif").exists()
    with pytest.raises(SystemExit) as exit_info:
        main([*arguments, "--seed", "3"])
    assert exit_info.value.code == 2
    assert "holds a model trained with other settings (seed 0 -> 3): pass --force" in capsys.readouterr().err
    assert (tmp_path / "model.zip").stat().st_mtime_ns == written
    main([*arguments, "--force"])
    assert (tmp_path / "model.zip").stat().st_mtime_ns != written


@pytest.mark.parametrize("flag", ["--timesteps", "--n-envs", "--n-drones", "--expert-steps"])
@pytest.mark.parametrize("value", ["0", "-5"])
def test_main_refuses_counts_below_one_before_any_work(tmp_path, capsys, flag, value):
    with pytest.raises(SystemExit) as exit_info:
        main([flag, value, "--output", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    assert f"{flag} must be a positive integer, got {value}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing written


def test_ctrl_c_during_training_saves_a_checkpoint_and_prints_the_resume_command(tmp_path):
    """A real Ctrl-C (SIGINT to the process) once PPO has logged an update: exit 130 and one line naming the way back."""
    arguments = [
        "--timesteps",
        "200000",
        "--n-envs",
        "2",
        "--n-drones",
        "2",
        "--expert-steps",
        "64",
        "--output",
        str(tmp_path),
    ]
    command = [sys.executable, "-m", "sb3_multicritic", *arguments]
    returncode, err = signal_once_logged(command, tmp_path, "logs/attempt_0/progress.csv", signal.SIGINT)
    assert returncode == 130, err
    told = [line for line in err.splitlines() if line.strip() and not line.startswith(("pybullet build time", "Ctrl-C"))]
    assert len(told) == 1 and told[0].startswith("interrupted: checkpoint at ")
    assert told[0].endswith("resume with: python -m sb3_multicritic " + " ".join(arguments))
    checkpoint = MultiCriticPPO.load(tmp_path / "checkpoint.zip")
    assert 0 < checkpoint.num_timesteps < 200_000 and checkpoint.num_timesteps % (512 * 2) == 0  # a rollout's start
    assert not (tmp_path / "model.zip").exists() and not (tmp_path / "model.json").exists()


KILL_ARGUMENTS = ["--timesteps", "6144", "--n-envs", "2", "--n-drones", "2", "--expert-steps", "2048"]


def _run_main(output, kill_when=None):
    """``python -m sb3_multicritic`` into ``output``; with ``kill_when(output, printed)``, SIGKILLed once that holds."""
    environment = {**os.environ, "PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-m", "sb3_multicritic", *KILL_ARGUMENTS, "--output", str(output)]
    log = output.parent / f"{output.name}.log"
    with open(log, "w") as printed:
        process = subprocess.Popen(command, stdout=printed, stderr=subprocess.STDOUT, env=environment)
    try:
        if kill_when is None:
            assert process.wait(timeout=600) == 0, log.read_text()
            return
        deadline = time.monotonic() + 300
        while process.poll() is None and not kill_when(output, log.read_text()) and time.monotonic() < deadline:
            time.sleep(0.02)
        process.kill()
        assert process.wait() == -signal.SIGKILL, "the command ended before the phase: " + log.read_text()
    finally:
        process.kill()


@pytest.fixture(scope="module")
def uninterrupted_output(tmp_path_factory):
    output = tmp_path_factory.mktemp("uninterrupted")
    _run_main(output)
    return output


@pytest.fixture(scope="module")
def uninterrupted(uninterrupted_output):
    return MultiCriticPPO.load(uninterrupted_output / "model.zip")


PHASES = {
    "cloning": lambda output, printed: "behavior cloning: collecting" in printed,
    "ppo": lambda output, printed: (output / "checkpoint.zip").exists(),
    "save": lambda output, printed: (output / "model.zip").exists(),
    "replay": lambda output, printed: (output / "model.json").exists(),
}


@pytest.mark.parametrize("phase", sorted(PHASES))
def test_a_run_killed_in_any_phase_ends_as_an_uninterrupted_one_when_run_again(tmp_path, uninterrupted, phase):
    """SIGKILL in the cloning, in PPO (after a checkpoint), at the save or in the replay; then the same command again."""
    _run_main(tmp_path, kill_when=PHASES[phase])
    _run_main(tmp_path)
    model = MultiCriticPPO.load(tmp_path / "model.zip")
    assert model.num_timesteps == uninterrupted.num_timesteps == 6144
    # The entry's critics' warm-up (40960 steps) outlasts this budget: the actor is the clone in every run, cloned once.
    assert model.value_warmup_until == uninterrupted.value_warmup_until
    actor = [name for name in model.policy.state_dict() if not name.startswith(("value_net", "mlp_extractor.value"))]
    for name in actor:
        assert th.equal(model.policy.state_dict()[name], uninterrupted.policy.state_dict()[name]), name
    for name in ("model.json", "replay.gif", "trajectories.png", "learning_curve.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert not (tmp_path / "checkpoint.zip").exists() and not list(tmp_path.glob(".*.tmp*"))


def test_a_rerun_keeps_a_complete_model_and_discards_the_checkpoint_left_beside_it(tmp_path, uninterrupted_output):
    """A run killed after writing ``model.json``, before discarding its checkpoint: the rerun keeps the model only."""
    output = tmp_path / "run"
    shutil.copytree(uninterrupted_output, output)
    shutil.copy(output / "model.zip", output / "checkpoint.zip")
    trained = (output / "model.zip").stat().st_mtime_ns
    _run_main(output)
    assert (output / "model.zip").stat().st_mtime_ns == trained  # kept, not trained again
    assert not (output / "checkpoint.zip").exists()
