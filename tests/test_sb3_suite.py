"""SB3's own PPO tests (its maintainers' suite, from its source distribution) with MultiCriticPPO(critic="single")
in place of PPO: the drop-in promise, checked by SB3's tests rather than ours."""

import os
import re
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest
import stable_baselines3

PLUGIN_DIR = Path(__file__).parent / "sb3_suite"
#: SB3 test modules that cannot be imported here: test_utils.py needs ale_py (Atari).
IGNORED = ("test_utils.py",)


@pytest.fixture(scope="module")
def sb3_tests(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``tests/`` folder of the source distribution of the installed SB3 release, from the package index."""
    version = stable_baselines3.__version__
    folder = tmp_path_factory.mktemp("sb3_sdist")
    download = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "download",
            f"stable-baselines3=={version}",
            "--no-binary",
            ":all:",
            "--no-deps",
            "--quiet",
            "--dest",
            str(folder),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    archives = list(folder.glob("*.tar.gz"))
    if download.returncode != 0 or len(archives) != 1:
        pytest.fail(
            f"could not download the source distribution of stable-baselines3=={version} (its tests): "
            f"{download.stderr[-1000:]}"
        )
    with tarfile.open(archives[0]) as archive:
        archive.extractall(folder, filter="data")
    (tests,) = folder.glob("stable_baselines3-*/tests")
    return tests


def test_sb3_ppo_tests_pass_with_multicritic_ppo(sb3_tests: Path):
    command = [
        sys.executable,
        "-m",
        "pytest",
        "-p",
        "sb3_ppo_plugin",
        "-p",
        "no:cacheprovider",
        "-k",
        "ppo or PPO",
        *(f"--ignore={sb3_tests / name}" for name in IGNORED),
        str(sb3_tests),
    ]
    result = subprocess.run(
        command,
        cwd=sb3_tests.parent,
        capture_output=True,
        text=True,
        timeout=1800,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(PLUGIN_DIR), os.environ.get("PYTHONPATH", "")])},
    )
    report = result.stdout[-4000:]
    assert "stable_baselines3.PPO is sb3_ppo_plugin.PPO" in result.stdout, result.stdout[:2000]
    assert result.returncode == 0, report
    passed = re.search(r"(\d+) passed", report)
    assert passed is not None and int(passed.group(1)) >= 100, report  # 116 with SB3 2.9.2, as many as with SB3's PPO
