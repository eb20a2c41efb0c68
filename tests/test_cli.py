"""Every command: an expected failure is one line naming it (exit code 1), the traceback only with ``--debug``."""

import pytest

from sb3_multicritic.__main__ import main as train_main
from sb3_multicritic.evaluation import main as evaluation_main
from sb3_multicritic.experiments.__main__ import main as experiments_main
from sb3_multicritic.replay import main as replay_main
from sb3_multicritic.tools.cli import run_command
from sb3_multicritic.zoo.__main__ import main as zoo_main

NAV = "quad_envs/MultiQuadNav-v0"


def cases(tmp_path):
    garbled = tmp_path / "garbled.zip"
    garbled.write_text("not a zip")
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    return [
        (evaluation_main, [str(tmp_path / "missing.zip"), "--env", NAV], "No model file at"),
        (evaluation_main, [str(garbled), "--env", NAV], "is not a model zip saved by Stable-Baselines3"),
        (replay_main, [str(tmp_path / "missing.zip"), "--env", NAV], "No model file at"),
        (
            experiments_main,
            ["report", "--root", str(tmp_path / "empty"), "--out", str(tmp_path / "report")],
            "No complete run",
        ),
        (train_main, ["--timesteps", "64", "--output", str(a_file)], "File exists"),  # an output that is a file
        (
            zoo_main,
            ["train", "--algo", "mcppo", "--env", NAV, "--env-kwargs", "n_drone:3", "-n", "64", "-f", str(tmp_path)],
            "takes no argument 'n_drone'",
        ),
        (
            evaluation_main,
            [str(tmp_path / "missing.zip"), "--env", NAV, "--env-kwargs", "n_drone:3"],
            "quad_envs/MultiQuadNav-v0 takes no argument 'n_drone'",  # the env is checked before the model is read
        ),
        (replay_main, [str(tmp_path / "missing.zip"), "--env", NAV, "--env-kwargs", "wind:storm"], "wind"),
    ]


@pytest.mark.parametrize("case", range(8))
def test_an_expected_error_is_one_line_and_the_traceback_needs_debug(tmp_path, capsys, case):
    main, arguments, message = cases(tmp_path)[case]
    with pytest.raises(SystemExit) as exit_info:
        run_command(main, arguments)
    assert exit_info.value.code == 1
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("pybullet build time")]
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0] and "--debug shows the traceback" in err[0]
    with pytest.raises(Exception, match=message):
        run_command(main, [*arguments, "--debug"])


def test_ctrl_c_is_one_line_with_exit_code_130(capsys):
    def interrupted(argv):
        raise KeyboardInterrupt

    with pytest.raises(SystemExit) as exit_info:
        run_command(interrupted, [])
    assert exit_info.value.code == 130 and capsys.readouterr().err.count("\n") == 1


def test_evaluation_refuses_no_episodes(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        evaluation_main([str(tmp_path / "model.zip"), "--env", NAV, "--episodes", "0"])
    assert exit_info.value.code == 2 and "--episodes must be a positive integer, got 0" in capsys.readouterr().err
