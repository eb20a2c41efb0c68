"""Fleets that change during the episode: joins, departures at the target, absences and returns, on both backends."""

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env

from quad_envs import MultiQuadNavEnv
from quad_envs.fleet_dynamics import ServiceSchedule

NAV = "quad_envs/MultiQuadNav-v0"
#: every change at once, quickly: joins in the first second, departures after 0.5 s at the target, absences
DYNAMIC = dict(
    n_drones=4,
    collision_mode="remove",
    collision_model="sphere",
    join_window=(0.2, 1.0),
    hold_seconds=0.5,
    absence_seconds=(0.5, 1.5),
    service_seconds=(0.5, 1.5),
    observe_neighbors=2,
)


def _run_both(steps, seed=3, **kwargs):
    """The Bullet env (seed s + 1) and env 1 of a batch of 2 (seed s), the scripted fleet's actions of the Bullet
    env: per step the Bullet env's (alive, at_target, obs) and the largest differences to the batched env."""
    bullet = gym.make(NAV, **kwargs).unwrapped
    batched = gym.make_vec(NAV, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    obs_b, info_b = bullet.reset(seed=seed + 1)
    obs_v, info_v = batched.reset(seed=seed)
    np.testing.assert_array_equal(obs_b, obs_v[1])
    np.testing.assert_array_equal(info_b["alive"], info_v["alive"][1])
    alive, obs_error = [info_b["alive"].copy()], 0.0
    for t in range(steps):
        action = bullet.scripted_action()
        obs_b, _, terminated, truncated, info_b = bullet.step(action)
        obs_v, _, terminated_v, truncated_v, info_v = batched.step(np.stack([action, action]))
        done = terminated_v[1] or truncated_v[1]
        final_obs, final = (info_v["final_obs"][1], info_v["final_info"]) if done else (obs_v[1], info_v)
        obs_error = max(obs_error, np.abs(obs_b - final_obs).max())
        for key in ("alive", "at_target", "collided"):
            np.testing.assert_array_equal(info_b[key], final[key][1], err_msg=f"{key} at step {t}")
        assert (terminated, truncated) == (terminated_v[1], truncated_v[1]), f"episode end at step {t}"
        alive.append(info_b["alive"].copy())
        if terminated or truncated:
            break
    bullet.close()
    return np.array(alive), obs_error


def test_drones_join_and_leave_within_one_episode_and_the_batched_env_agrees_with_bullet():
    alive, obs_error = _run_both(240, **DYNAMIC)
    changes = np.diff(alive.astype(int), axis=0)
    assert (changes == 1).any() and (changes == -1).any(), "drones join and leave"
    assert (changes[:, 1:] == 1).sum() > 3, "some dynamic drone joins more than once (comes back after an absence)"
    assert obs_error <= 1e-5


def test_check_env_passes_on_the_dynamic_settings():
    check_env(MultiQuadNavEnv(**DYNAMIC), skip_render_check=True)


def test_a_drone_that_held_its_target_departs_counts_as_at_target_and_is_out_of_the_arena():
    starts = np.array([[-0.6, 0.0, 1.0], [0.6, 0.0, 1.0]])
    targets = starts + [[0.0, 0.0, 0.1], [0.0, 0.0, 0.6]]  # drone 0 starts within its target radius
    env = MultiQuadNavEnv(n_drones=2, fixed_drones=2, hold_seconds=0.5, collision_mode="remove", render_mode="rgb_array")
    env.reset(seed=0, options=dict(starts=starts, targets=targets))
    env.render()
    hold = int(0.5 * env.control_hz)
    for t in range(1, hold + 1):
        _, reward, terminated, _, info = env.step(np.zeros(6, dtype=np.float32))
        assert not terminated
    assert info["alive"].tolist() == [False, True] and info["at_target"][0]
    body, client = env.task.physics.fleet.bodies[0], env.task.physics.fleet.client
    assert p.getBasePositionAndOrientation(body, physicsClientId=client)[0][2] < -100, "parked out of the camera's view"
    env.render()
    marker = env._target_markers[0]
    assert p.getBasePositionAndOrientation(marker, physicsClientId=client)[0][2] < -100, "its target is not drawn"
    # drone 1 flies through where drone 0 was: never a collision of drone 0, its reward and slot zero
    env.task.state[0, 1, 0:3] = starts[0]
    _, _, _, _, info = env.step(np.zeros(6, dtype=np.float32))
    assert not info["collided"].any() and info["reward_vector"][0] == 0.0 and info["at_target"][0]


def test_the_episode_ends_when_every_drone_has_departed_at_its_target():
    starts = np.array([[-0.6, 0.0, 1.0], [0.6, 0.0, 1.0]])
    env = MultiQuadNavEnv(n_drones=2, fixed_drones=2, hold_seconds=0.2, collision_mode="remove")
    env.reset(seed=0, options=dict(starts=starts, targets=starts))
    for t in range(1, 100):
        _, _, terminated, truncated, info = env.step(np.zeros(6, dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and t == int(round(0.2 * env.control_hz)) and info["is_success"]
    assert not info["alive"].any() and info["at_target"].all()


def test_a_drone_back_from_an_absence_has_a_new_start_and_target():
    env = MultiQuadNavEnv(n_drones=3, absence_seconds=(0.3, 0.3), service_seconds=(0.3, 0.6), collision_mode="remove")
    env.reset(seed=0)
    seen = {1: [env.targets[1].copy()], 2: [env.targets[2].copy()]}
    previous = env.alive.copy()
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(np.zeros(9, dtype=np.float32))
        for i in (1, 2):
            if info["alive"][i] and not previous[i]:
                seen[i].append(env.targets[i].copy())
                assert np.linalg.norm(env.positions[i] - env.positions[0]) >= env.collision_distance
        previous = info["alive"].copy()
        if terminated or truncated:
            break
    for i in (1, 2):
        assert len(seen[i]) >= 3, f"drone {i} came back more than once"
        assert len({tuple(t) for t in seen[i]}) == len(seen[i]), "a new target each time"
    assert env.alive[0] or env.task.finished[0, 0], "the fixed drone is never out of service"


def test_the_service_schedule_is_shared_by_the_envs_and_can_idle_a_slot_for_whole_rollouts():
    kwargs = dict(n_drones=3, absence_seconds=(10.0, 20.0), service_seconds=(2.0, 4.0), absence_seed=5)
    batched = gym.make_vec(NAV, num_envs=16, vectorization_mode="vector_entry_point", **kwargs)
    bullet = MultiQuadNavEnv(**kwargs)
    batched.reset(seed=0)
    bullet.reset(seed=99)
    absent_everywhere, longest = 0, 0
    for _ in range(900):
        _, _, _, _, info = batched.step(np.zeros((16, 9), dtype=np.float32))
        _, _, _, _, info_b = bullet.step(np.zeros(9, dtype=np.float32))
        schedule = batched.dynamics.schedule.out_of_service(batched.task.clock)
        np.testing.assert_array_equal(bullet.dynamics.schedule.out_of_service(bullet.task.clock), schedule)
        out = ~info["alive"][:, 2]
        np.testing.assert_array_equal(out, schedule[2])  # hovering: absent exactly when out of service
        assert info_b["alive"][2] == info["alive"][0, 2]
        absent_everywhere = absent_everywhere + 1 if out.all() else 0
        longest = max(longest, absent_everywhere)
    assert longest >= 300, f"drone 2 absent from all 16 envs for {longest} steps (a rollout is 128)"


def test_the_service_schedule_alternates_within_its_windows():
    schedule = ServiceSchedule(np.array([False, True]), (10, 20), (30, 40), seed=1)
    out = np.array([schedule.out_of_service(t)[1] for t in range(2000)])
    assert not any(schedule.out_of_service(t)[0] for t in range(0, 2000, 7))
    edges = np.flatnonzero(np.diff(out.astype(int)))
    lengths = np.diff(edges)
    absent = lengths[0::2] if out[edges[0] + 1] else lengths[1::2]
    present = lengths[1::2] if out[edges[0] + 1] else lengths[0::2]
    assert absent.min() >= 30 and absent.max() <= 40 and present.min() >= 10 and present.max() <= 20
    back = schedule.returns(int(edges[0]) + 1)
    assert out[edges[0] + 1] and back[1] == edges[1] + 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(join_window=(2.0, 1.0)), r"join_window must be two numbers of seconds \(lo, hi\) with 0 <= lo <= hi"),
        (dict(join_window=(0.0, 1.0), join_steps=[0, 3]), "join_steps and join_window both set"),
        (dict(fixed_drones=0, join_window=(0.0, 1.0)), r"fixed_drones must be an integer in \[1, n_drones=2\], got 0"),
        (dict(hold_seconds=0.0), "hold_seconds must be a finite number > 0"),
        (dict(absence_seconds=(0.0, 1.0)), r"absence_seconds must be two numbers of seconds \(lo, hi\) with 0 < lo"),
        (dict(absence_seconds=3.0), r"absence_seconds must be two numbers of seconds"),
        (dict(absence_seed=-1, absence_seconds=(1.0, 2.0)), "absence_seed must be an integer >= 0, got -1"),
    ],
)
def test_impossible_dynamic_settings_name_the_argument(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MultiQuadNavEnv(n_drones=2, **kwargs)


def test_the_evaluation_counts_the_drones_present_and_its_batched_form_agrees():
    from sb3_multicritic.common.evaluation import evaluate, evaluate_vector

    class Hover:  # the zero command holds position
        def predict(self, obs, deterministic=True):
            return np.zeros((*obs.shape[:-1], 12), dtype=np.float32), None

    kwargs = dict(DYNAMIC, collision_mode="end", episode_seconds=3.0)
    counted = []
    callback = lambda s: counted.append((s["episode"], s["info"]["alive"].sum())) if s["step"] else None  # noqa: E731
    metrics = evaluate(Hover(), MultiQuadNavEnv(**kwargs), episodes=2, seed=0, callback=callback)
    by_hand = np.mean([np.mean([a for e, a in counted if e == episode]) for episode in (0, 1)])
    assert metrics["mean_present"] == pytest.approx(by_hand) and 1.0 <= by_hand < 4.0
    # the batched form plays its episodes at once, so on the same clock: it agrees where no absence schedule runs
    kwargs.pop("absence_seconds")
    metrics = evaluate(Hover(), MultiQuadNavEnv(**kwargs), episodes=2, seed=0)
    batched = gym.make_vec(NAV, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    assert evaluate_vector(Hover(), batched, seed=0)["mean_present"] == pytest.approx(metrics["mean_present"], abs=1e-9)
