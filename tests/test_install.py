"""A regular (non-editable) install: the package and its shipped zoo_configs/ work away from the repository."""

import json
import os
import re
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


def _wheel(tmp_path: Path) -> Path:
    """The wheel CI built (``SB3_MULTICRITIC_WHEEL``), else one built here from a copy of the sources."""
    built = os.environ.get("SB3_MULTICRITIC_WHEEL")
    if built:
        return Path(built)
    source = tmp_path / "source"
    shutil.copytree(
        REPO, source, ignore=shutil.ignore_patterns(".*", "build", "dist", "docs", "*.egg-info", "__pycache__", "logs", "runs")
    )
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(source)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    (wheel,) = wheels.glob("sb3_multicritic-*.whl")
    return wheel


def test_every_shipped_config_is_installed():
    listed = (REPO / "setup.cfg").read_text().split("[options.data_files]")[1].split("\n[")[0]
    assert {path.name for path in (REPO / "zoo_configs").glob("*.yml")} == set(re.findall(r"zoo_configs/(\S+\.yml)", listed))


def test_the_wheel_without_extras_in_a_fresh_venv_trains_runs_the_grid_evaluates_and_replays(tmp_path):
    """The user's first minutes on a plain install: ``pip install sb3-multicritic`` (no extras) in a new venv."""
    wheel = _wheel(tmp_path)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet"]
    subprocess.run([*pip, "torch==2.13.0"], check=True, capture_output=True, timeout=900)  # the CPU build (README)
    subprocess.run([*pip, str(wheel)], check=True, capture_output=True, timeout=900)
    work = tmp_path / "work"
    work.mkdir()
    environment = {**os.environ, "PYTHONPATH": "", "MPLBACKEND": "Agg"}

    def run(*command: str, check: bool = True) -> subprocess.CompletedProcess:
        done = subprocess.run(
            list(command), cwd=work, capture_output=True, text=True, timeout=900, env=environment, check=False
        )
        assert not check or done.returncode == 0, f"{command}: {done.stdout[-2000:]}\n{done.stderr[-3000:]}"
        return done

    bin_ = venv / "bin"
    python = str(bin_ / "python")
    missing = run(python, "-c", "import rl_zoo3", check=False)
    assert missing.returncode != 0  # no extras: the test is about a plain install
    assert "--n-drones" in run(str(bin_ / "mcppo-train"), "--help").stdout
    run(str(bin_ / "mcppo-train"), "--timesteps", "1024", "--n-envs", "2", "--n-drones", "2", "--expert-steps", "256")
    for name in ("model.zip", "replay.gif", "trajectories.png", "provenance.json"):
        assert (work / "runs" / "mcppo_nav4" / name).is_file(), name
    grid = ["-m", "sb3_multicritic.experiments", "run", "--root", "grid", "--n-drones", "2", "--critics", "multi"]
    grid += ["--seeds", "1", "--timesteps", "2048", "--hyperparams", "n_envs:4", "n_steps:128", "batch_size:256"]
    grid += ["--env-kwargs", "collision_penalty:20"]
    run(python, *grid)  # the quick profile's default config, the shipped zoo_configs/mcppo_from_scratch.yml
    (model,) = (work / "grid").glob("**/model.zip")
    metrics = json.loads((model.parent / "metrics.json").read_text())
    assert metrics["precision"] == "float32" and metrics["ratio"] == "per_dim" and metrics["normalize_value"] is False
    assert metrics["env_kwargs"]["observe_neighbors"] == 3 and metrics["env_kwargs"]["collision_penalty"] == 20  # merged
    evaluation = run(str(bin_ / "mcppo-evaluate"), str(model), "--episodes", "2")
    assert "at_target_rate" in evaluation.stdout
    run(str(bin_ / "mcppo-replay"), str(model), "--gif", "replay.gif", "--png", "replay.png")
    assert (work / "replay.gif").stat().st_size > 0 and (work / "replay.png").stat().st_size > 0
    zoo = run(
        python, "-m", "sb3_multicritic.zoo", "train", "--algo", "mcppo", "--env", "quad_envs/MultiQuadNav-v0", check=False
    )
    assert zoo.returncode == 1 and zoo.stderr.count("\n") == 1 and "sb3-multicritic[zoo]" in zoo.stderr, zoo.stderr
