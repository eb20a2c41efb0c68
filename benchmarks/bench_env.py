"""Env throughput: the Bullet env against a plain PyBullet loop doing the same physics, and the batched env
against the Bullet env, in drone-steps per CPU-second.

For each number of drones and action model (wind on: turbulence), the env flies a fixed action that keeps
the fleet airborne (hover rotor commands, or a zero velocity command), and a plain loop makes the same
Bullet calls the env needs: per physics substep one body-frame force and torque per drone and a step (plus,
for the direction model, the state reads its onboard controller needs), per control step the state reads
and the contact query. The plain loop is the floor the env cannot beat. Runs alternate; the table shows
medians. The batched env (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``) steps E envs x N
drones with turbulence, sphere collisions, observations and rewards (episodes that end are reset inside the
step, as in training), timed in CPU seconds of this one process; its ratio is to the Bullet env's drone-steps/s
at the same N, measured in the same run. Writes ``benchmarks/results/bench_env.json``.

    python benchmarks/bench_env.py [--drones 1 2 4 7 14 32] [--steps 300] [--repeats 5]
                                   [--envs 1 16 64 256 1024] [--batched-drones 1 4 14 32]
"""

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pybullet as p
from rich.console import Console
from rich.table import Table

import quad_envs  # noqa: F401  (registers the ids and their vector entry points)
from quad_envs import MultiQuadNavEnv
from quad_envs.bullet import BulletFleet


def env_steps_per_second(n_drones: int, action_model: str, steps: int) -> tuple[float, float]:
    """Steps/s of the env, and its reset time per drone in ms."""
    env = MultiQuadNavEnv(n_drones=n_drones, action_model=action_model, wind="turbulence", episode_seconds=1e6)
    env.reset(seed=0)
    per_drone = env.model.hover_command if action_model == "motor" else 0.0
    action = np.full(env.action_space.shape, per_drone, dtype=np.float32)
    for _ in range(10):
        env.step(action)
    start = time.process_time()
    for _ in range(steps):
        env.step(action)
    rate = steps / (time.process_time() - start)
    start = time.process_time()
    for _ in range(20):
        env.reset()
    reset_ms = (time.process_time() - start) / 20 * 1e3 / n_drones
    env.close()
    return rate, reset_ms


def batched_drone_steps_per_cpu_second(n_envs: int, n_drones: int, action_model: str) -> tuple[float, float]:
    """Drone-steps per CPU-second of the batched env, and the CPU seconds of its first step (numba's compile or cache load)."""
    env = gym.make_vec(
        "quad_envs/MultiQuadNav-v0",
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        n_drones=n_drones,
        action_model=action_model,
        wind="turbulence",
    )
    env.reset(seed=0)
    per_drone = env.model.hover_command if action_model == "motor" else 0.0
    action = np.full(env.action_space.shape, per_drone, dtype=np.float32)
    start = time.process_time()
    env.step(action)
    first = time.process_time() - start
    for _ in range(env.unwrapped.max_episode_steps):  # past the first episodes, which all start (and may end) at once
        env.step(action)
    steps, start = 0, time.process_time()
    while steps < 5 or time.process_time() - start < 0.5:  # at least 0.5 CPU-seconds per sample: hundreds of resets
        env.step(action)
        steps += 1
    return steps * n_envs * n_drones / (time.process_time() - start), first


def plain_loop_steps_per_second(n_drones: int, action_model: str, steps: int) -> float:
    """Steps/s of bare pybullet calls: the same substeps, forces, reads and contact query as the env."""
    fleet = BulletFleet(n_drones, MultiQuadNavEnv.model, 240)
    for i in range(n_drones):
        fleet.place(i, np.array([0.4 * i, 0.0, 1.0]))
    cid, bodies = fleet.client, fleet.bodies
    force, torque, origin = (0.0, 0.0, MultiQuadNavEnv.model.weight), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    apply_force, apply_torque, link = p.applyExternalForce, p.applyExternalTorque, p.LINK_FRAME
    get_pose, get_velocity = p.getBasePositionAndOrientation, p.getBaseVelocity
    read_every_substep = action_model == "direction"

    def control_step() -> None:
        for _ in range(8):
            for body in bodies:
                apply_force(body, -1, force, origin, link, cid)
                apply_torque(body, -1, torque, link, cid)
            p.stepSimulation(cid)
            if read_every_substep:
                for body in bodies:
                    get_pose(body, cid), get_velocity(body, cid)
        if not read_every_substep:
            for body in bodies:
                get_pose(body, cid), get_velocity(body, cid)
        p.getContactPoints(physicsClientId=cid)

    for _ in range(10):
        control_step()
    start = time.process_time()
    for _ in range(steps):
        control_step()
    rate = steps / (time.process_time() - start)
    fleet.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drones", type=int, nargs="+", default=[1, 2, 4, 7, 14, 32])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 16, 64, 256, 1024])
    parser.add_argument("--batched-drones", type=int, nargs="+", default=[1, 4, 14, 32])
    parser.add_argument("--output", type=Path, default=Path(__file__).parent / "results" / "bench_env.json")
    args = parser.parse_args()

    configs = [(n, model) for n in sorted({*args.drones, *args.batched_drones}) for model in ("motor", "direction")]
    samples = {config: dict(env=[], reset=[], plain=[]) for config in configs}
    for _ in range(args.repeats):
        for n, model in configs:
            rate, reset_ms = env_steps_per_second(n, model, args.steps)
            samples[(n, model)]["env"].append(rate)
            samples[(n, model)]["reset"].append(reset_ms)
            samples[(n, model)]["plain"].append(plain_loop_steps_per_second(n, model, args.steps))

    table = Table(title=f"quad_envs, 240 Hz physics, 30 Hz control, turbulence, per CPU-second, median of {args.repeats}")
    for column in ("drones", "action model", "env steps/s", "plain loop steps/s", "env / plain", "reset ms/drone"):
        table.add_column(column, justify="right")
    rows = []
    for n, model in configs:
        medians = {key: float(np.median(values)) for key, values in samples[(n, model)].items()}
        ratio = medians["env"] / medians["plain"]
        rows.append(
            dict(
                n_drones=n,
                action_model=model,
                env_steps_per_s=medians["env"],
                plain_steps_per_s=medians["plain"],
                ratio=ratio,
                reset_ms_per_drone=medians["reset"],
                samples=samples[(n, model)],
            )
        )
        table.add_row(
            str(n), model, f"{medians['env']:,.0f}", f"{medians['plain']:,.0f}", f"{ratio:.2f}x", f"{medians['reset']:.3f}"
        )
    Console().print(table)

    batched_configs = [(e, n, model) for n in args.batched_drones for model in ("motor", "direction") for e in args.envs]
    batched = {config: dict(rate=[], first=[]) for config in batched_configs}
    for _ in range(args.repeats):
        for e, n, model in batched_configs:
            rate, first = batched_drone_steps_per_cpu_second(e, n, model)
            batched[(e, n, model)]["rate"].append(rate)
            batched[(e, n, model)]["first"].append(first)
    table = Table(
        title=f"batched env against the Bullet env: drone-steps per CPU-second, turbulence, sphere collisions, "
        f"observations and rewards, median of {args.repeats}"
    )
    for column in ("envs", "drones", "action model", "batched", "Bullet env", "batched / Bullet", "first step s"):
        table.add_column(column, justify="right")
    batched_rows = []
    for e, n, model in batched_configs:
        rate, first = float(np.median(batched[(e, n, model)]["rate"])), float(max(batched[(e, n, model)]["first"]))
        bullet = n * next(row["env_steps_per_s"] for row in rows if row["n_drones"] == n and row["action_model"] == model)
        batched_rows.append(
            dict(
                n_envs=e,
                n_drones=n,
                action_model=model,
                drone_steps_per_cpu_s=rate,
                bullet_drone_steps_per_s=bullet,
                ratio=rate / bullet,
                first_step_s=first,
                samples=batched[(e, n, model)]["rate"],
            )
        )
        table.add_row(str(e), str(n), model, f"{rate:,.0f}", f"{bullet:,.0f}", f"{rate / bullet:.0f}x", f"{first:.2f}")
    Console().print(table)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(dict(steps=args.steps, repeats=args.repeats, rows=rows, batched=batched_rows), indent=2))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
