"""A regular (non-editable) install: the package and its shipped zoo_configs/ work away from the repository."""

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_a_regular_install_finds_the_shipped_configs(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    # The test environment's dependencies (torch, SB3, rl_zoo3, ...) for the new venv; not its .pth files, so not
    # this project's editable install.
    site = Path(sysconfig.get_path("purelib", vars={"base": str(venv), "platbase": str(venv)}))
    site.mkdir(parents=True, exist_ok=True)
    (site / "test_dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    # A copy of the sources (the build writes beside them); --ignore-installed keeps pip from uninstalling the test
    # environment's own install of the project.
    source = tmp_path / "source"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(".*", "build", "*.egg-info", "__pycache__", "logs", "runs"))
    install = [
        sys.executable,
        "-m",
        "pip",
        "install",
        "--quiet",
        "--no-deps",
        "--no-build-isolation",
        "--ignore-installed",
        "--prefix",
        str(venv),
    ]
    subprocess.run([*install, str(source)], check=True, capture_output=True, timeout=600)
    python = venv / "bin" / "python"
    script = (
        "import sb3_multicritic, sb3_multicritic.zoo as z; print(sb3_multicritic.__file__); print(z.default_config('mcppo'))"
    )
    where = subprocess.run(
        [str(python), "-c", script], cwd=tmp_path, check=True, capture_output=True, text=True
    ).stdout.split()
    assert where[0].startswith(str(venv)) and where[1] == str(venv / "zoo_configs" / "mcppo.yml")
    train = [
        "train",
        "--algo",
        "mcppo",
        "--env",
        "sb3_multicritic/MultiAgentGoal-v0",
        "-n",
        "256",
        "-f",
        "logs",
        "--eval-freq",
        "-1",
        "-params",
        "n_envs:2",
        "n_steps:64",
        "batch_size:64",
        "n_epochs:1",
    ]
    subprocess.run(
        [str(python), "-m", "sb3_multicritic.zoo", *train], cwd=tmp_path, check=True, capture_output=True, timeout=600
    )
    assert len(list((tmp_path / "logs" / "mcppo").glob("*/*.zip"))) == 1
