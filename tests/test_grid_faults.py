"""The grid under faults, tried by killing processes: the runner, one worker; and memory over many runs."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pybullet as p
import pytest

from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.experiments import grid, run_grid
from sb3_multicritic.experiments.grid import RunLock, run_one

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

#: The grid of these tests (4 runs), for ``grid(**GRID, timesteps=...)`` here and in the runner's process.
GRID = dict(
    env_id="quad_envs/MultiQuadNav-v0",
    n_drones=[2],
    critics=["single", "multi"],
    seeds=2,
    hyperparams=dict(n_envs=2, n_steps=64, batch_size=64, n_epochs=2),
    eval_episodes=1,
)
RUNNER = f"""
import sys
from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.experiments import grid, run_grid
specs = grid(**{GRID!r}, timesteps=int(sys.argv[2]))
print(" ".join(r["status"] for r in run_grid(specs, sys.argv[1], workers=2)), flush=True)
"""


def specs(timesteps: int):
    return grid(**GRID, timesteps=timesteps)


def start_runner(root: Path, timesteps: int) -> subprocess.Popen:
    command = [sys.executable, "-c", RUNNER, str(root), str(timesteps)]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


def workers_of(pid: int) -> list[int]:
    """The runner's grid worker processes (multiprocessing's spawned children, its resource tracker left out)."""
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [int(c) for c in children if "spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes().decode(errors="replace")]


def wait_until_training(root: Path, runner: subprocess.Popen, n_runs: int, timeout: float = 120.0) -> list[int]:
    """Wait until ``n_runs`` runs have logged a training iteration; return the runner's workers then."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        logs = [path for path in root.glob("**/logs/attempt_0/progress.csv") if path.stat().st_size > 0]
        if len(logs) >= n_runs:
            return workers_of(runner.pid)
        assert runner.poll() is None, "the grid ended before it was killed"
        time.sleep(0.2)
    raise AssertionError("the runs did not start training in time")


def test_killing_the_runner_kills_its_workers_and_a_rerun_completes_the_grid(tmp_path):
    runner = start_runner(tmp_path, 6144)
    workers = wait_until_training(tmp_path, runner, n_runs=2)
    assert len(workers) == 2
    runner.send_signal(signal.SIGKILL)
    runner.wait()
    deadline = time.monotonic() + 5.0
    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(pid) for pid in workers), "a grid worker outlived its runner"
    logs = sorted(tmp_path.glob("**/logs/attempt_0/progress.csv"))
    sizes = [path.stat().st_size for path in logs]
    time.sleep(1.0)
    assert [path.stat().st_size for path in logs] == sizes  # nobody trains on

    results = run_grid(specs(6144), tmp_path, workers=2)  # the rerun takes the killed runs' locks at once
    assert {r["status"] for r in results} <= {"done", "resumed"}  # resumed where a checkpoint was saved before the kill
    for spec in specs(6144):
        folder = tmp_path / spec.name
        assert json.loads((folder / "metrics.json").read_text())["num_timesteps"] == 6144
        assert not (folder / "checkpoint.zip").exists() and not list(folder.glob(".*tmp*"))
        assert len(list((folder / "logs").glob("attempt_*"))) <= 2


def logged_steps(root: Path) -> dict[str, int]:
    """The last ``time/total_timesteps`` each run below ``root`` has logged, by run folder."""
    steps = {}
    for path in root.glob("**/logs/attempt_0/progress.csv"):
        rows = path.read_text().splitlines()
        if len(rows) > 1:
            column = rows[0].split(",").index("time/total_timesteps")
            steps[str(path.parents[2].relative_to(root))] = int(float(rows[-1].split(",")[column]))
    return steps


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_stopping_the_runner_checkpoints_the_runs_in_progress_and_a_rerun_resumes_them(tmp_path, signum):
    """Ctrl-C or SIGTERM to the runner: each worker saves the update it reached, long before its first checkpoint."""
    runner = start_runner(tmp_path, 128_000)  # checkpoints every 12,800 steps: none by the time it is stopped
    workers = wait_until_training(tmp_path, runner, n_runs=2)
    deadline = time.monotonic() + 60
    while len(steps := logged_steps(tmp_path)) < 2 or min(steps.values()) < 256:
        assert time.monotonic() < deadline, "the runs did not log two updates in time"
        time.sleep(0.1)
    before = logged_steps(tmp_path)
    runner.send_signal(signum)
    _, err = runner.communicate(timeout=120)
    assert runner.returncode != 0 and "stopping: 2 run(s) in progress save a checkpoint" in err
    assert not any(alive(pid) for pid in workers), "a grid worker outlived its runner"
    assert sorted(before) == sorted(spec.name for spec in specs(128_000)[:2])
    for name, steps in before.items():
        folder = tmp_path / name
        assert not (folder / "error.txt").exists() and not (folder / "metrics.json").exists()
        assert steps <= MultiCriticPPO.load(folder / "checkpoint.zip").num_timesteps < 12_800
    assert not (tmp_path / specs(128_000)[2].name / "checkpoint.zip").exists()  # queued: never started

    resumed = specs(2048)[:2]  # the stopped runs, to a budget they had not reached
    assert [r["status"] for r in run_grid(resumed, tmp_path, workers=2)] == ["resumed", "resumed"]
    for spec in resumed:
        assert json.loads((tmp_path / spec.name / "metrics.json").read_text())["num_timesteps"] == 2048
        assert not (tmp_path / spec.name / "checkpoint.zip").exists()


def test_a_killed_worker_fails_its_run_and_the_others_complete(tmp_path):
    runner = start_runner(tmp_path, 3072)
    victim = wait_until_training(tmp_path, runner, n_runs=1)[0]
    os.kill(victim, signal.SIGKILL)
    out, _ = runner.communicate(timeout=240)
    statuses = out.split()
    assert runner.returncode == 0 and sorted(statuses) == ["done", "done", "done", "failed"], out
    failed = specs(3072)[statuses.index("failed")]
    assert "killed by signal 9" in (tmp_path / failed.name / "error.txt").read_text()
    results = run_grid(specs(3072), tmp_path, workers=1)
    assert [r["status"] in (("done", "resumed") if r["name"] == failed.name else ("skipped",)) for r in results] == [True] * 4
    assert not (tmp_path / failed.name / "error.txt").exists()


def test_a_run_locked_by_a_live_process_is_left_to_it(tmp_path):
    spec = specs(256)[0]
    folder = tmp_path / spec.name
    folder.mkdir(parents=True)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            """
import sys, time
from sb3_multicritic.experiments.grid import RunLock
lock = RunLock(sys.argv[1])
assert lock.acquire(timeout=0)
print("locked", flush=True)
time.sleep(60)
""",
            str(folder),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        lock = RunLock(folder)
        assert not lock.acquire(timeout=0.5)
        result = run_one(spec, tmp_path)
        assert result["status"] == "busy" and str(holder.pid) in result["error"]
    finally:
        holder.kill()
        holder.wait()
    assert run_one(spec, tmp_path)["status"] == "done"  # the dead holder's lock is gone with it


def rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_memory_and_bullet_clients_stay_flat_over_runs(tmp_path):
    runs = grid(
        "quad_envs/MultiQuadNav-v0",
        [2],
        ["single", "hybrid", "multi"],
        seeds=2,
        timesteps=512,
        hyperparams=dict(n_envs=4, n_steps=64, batch_size=64, n_epochs=2),
        eval_episodes=1,
    )[:5]
    clients_before = sum(p.isConnected(i) for i in range(256))
    memory, clients = [], []
    for spec in runs:
        assert run_one(spec, tmp_path)["status"] == "done"
        memory.append(rss_mb())
        clients.append(sum(p.isConnected(i) for i in range(256)))
    assert clients == [clients_before] * 5  # every training and evaluation env closed
    assert memory[-1] - memory[1] < 60, memory  # 4 Bullet envs left open cost about 110 MB per run
