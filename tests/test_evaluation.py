"""sb3_multicritic.evaluation: the metrics of a trained model, and its command."""

import json

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from quad_envs import MultiQuadNavEnv
from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO, similarity
from sb3_multicritic.common.evaluation import evaluate, evaluate_vector
from sb3_multicritic.evaluation import main
from sb3_multicritic.tools.run_folders import saved_env
from sb3_multicritic.zoo.entry import zoo_env_kwargs


def test_metrics_are_those_of_the_episodes():
    model = MultiCriticPPO("MlpPolicy", make_vec_env(MultiAgentGoalEnv, n_envs=1), n_steps=32, batch_size=32)
    env = MultiAgentGoalEnv(n_agents=2)
    result = evaluate(model, env, episodes=3, seed=7)
    returns = np.array(result["episode_returns"])
    assert returns.shape == (3, 2) and result["mean_length"] == 32
    np.testing.assert_allclose(result["per_agent_return"], returns.mean(axis=0))
    assert result["aggregated_reward"] == pytest.approx(returns.mean(axis=0).sum())
    assert result["similarity"] == pytest.approx(similarity(returns.mean(axis=0)))
    assert result["collision_rate"] == 0.0 and result["success_rate"] == 0.0
    again = evaluate(model, MultiAgentGoalEnv(n_agents=2), episodes=3, seed=7)
    assert again["episode_returns"] == result["episode_returns"]  # seeded, deterministic


def test_command_on_a_fleet(tmp_path, capsys):
    env = make_vec_env(MultiQuadNavEnv, n_envs=1, env_kwargs=dict(n_drones=2, episode_seconds=1.0))
    MultiCriticPPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1).learn(32).save(tmp_path / "m.zip")
    main(
        [
            str(tmp_path / "m.zip"),
            "--env",
            "quad_envs/MultiQuadNav-v0",
            "--env-kwargs",
            "n_drones:2",
            "episode_seconds:1.0",
            "--episodes",
            "2",
            "--json",
            str(tmp_path / "evaluation.json"),
        ]
    )
    output = capsys.readouterr().out
    written = json.loads((tmp_path / "evaluation.json").read_text())
    assert written["env_id"] == "quad_envs/MultiQuadNav-v0" and written["episodes"] == 2
    assert written["env_kwargs"]["n_drones"] == 2 and written["env_kwargs"]["collision_mode"] == "end"
    assert len(written["episode_returns"]) == 2 and f"{written['at_target_rate']:.3f}" in output
    assert "at_target_rate" in output and "collision_rate" in output
    rows = [line for line in output.splitlines() if "rate" in line or "reward" in line]
    main(
        [str(tmp_path / "m.zip"), "--env", "quad_envs/MultiQuadNav-v0", "--env-kwargs", "n_drones:2", "episode_seconds:1.0"]
        + ["--episodes", "2", "--batched"]
    )
    batched = capsys.readouterr().out
    assert "(batched)" in batched and [line for line in batched.splitlines() if "rate" in line or "reward" in line] == rows
    with pytest.raises(ValueError, match="--batched needs an env with a batched version"):
        main([str(tmp_path / "m.zip"), "--env", "sb3_multicritic/MultiAgentGoal-v0", "--batched"])
    with pytest.raises(ValueError, match=r"m.zip was trained for observations .*\(30,\).*\(42,\).*pass the env arguments"):
        main(
            [
                str(tmp_path / "m.zip"),
                "--env",
                "quad_envs/MultiQuadNav-v0",
                "--env-kwargs",
                "n_drones:2",
                "observe_neighbors:1",
            ]
        )


class _Still:
    """A "model" whose action is all zeros (a drone fleet holds its starts)."""

    def __init__(self, size):
        self.size = size

    def predict(self, obs, deterministic=True):
        return np.zeros(self.size, dtype=np.float32), None


class _ToTarget:
    """A "model" that flies every drone straight at its target (from its slot's vector to the target)."""

    def __init__(self, n_drones):
        self.n_drones = n_drones

    def predict(self, obs, deterministic=True):
        slots = np.asarray(obs).reshape(*np.shape(obs)[:-1], self.n_drones, 15)
        return np.clip(10.0 * slots[..., 12:15], -1, 1).reshape(*np.shape(obs)[:-1], -1).astype(np.float32), None


def test_batched_evaluation_plays_the_bullet_evaluations_episodes():
    """One env per episode on the batched env, env e seeded seed + e: the metrics of evaluate's episodes on the
    Bullet env, with collisions, arrivals and episodes of different lengths among them."""
    kwargs = dict(n_drones=4, episode_seconds=3.0, swap_probability=1.0)
    on_bullet = evaluate(_ToTarget(4), MultiQuadNavEnv(**kwargs), episodes=8, seed=11)
    batched = gym.make_vec("quad_envs/MultiQuadNav-v0", num_envs=8, vectorization_mode="vector_entry_point", **kwargs)
    at_once = evaluate_vector(_ToTarget(4), batched, seed=11)
    assert 0 < on_bullet["collision_rate"] < 1 and 0 < on_bullet["at_target_rate"] < 1 and 0 < on_bullet["success_rate"]
    np.testing.assert_allclose(at_once["episode_returns"], on_bullet["episode_returns"], atol=1e-3)
    for key in ("collision_rate", "at_target_rate", "success_rate", "mean_length"):
        assert at_once[key] == on_bullet[key], key
    for key in ("closest_approach", "aggregated_reward", "similarity"):
        assert at_once[key] == pytest.approx(on_bullet[key], abs=1e-3), key


def test_closest_approach_is_the_smallest_gap_between_two_drones():
    env = MultiQuadNavEnv(n_drones=2, episode_seconds=0.5, arena_half_width=3.0)
    starts = [[0.0, 0.0, 1.0], [0.0, 0.7, 1.0]]
    result = evaluate(_Still(6), _FixedStarts(env, starts), episodes=2)
    assert result["closest_approach"] == pytest.approx(0.7, abs=0.02)  # hovering drones drift by millimetres
    assert np.isnan(evaluate(_Still(4), MultiAgentGoalEnv(n_agents=2), episodes=1)["closest_approach"])


class _FixedStarts:
    """The env, reset to given starts."""

    def __init__(self, env, starts):
        self.env, self.starts = env, starts

    def reset(self, seed=None):
        return self.env.reset(seed=seed, options=dict(starts=self.starts))

    def step(self, action):
        return self.env.step(action)


def test_a_grid_run_folder_gives_the_env_and_its_arguments(tmp_path, capsys):

    import quad_envs  # noqa: F401
    from sb3_multicritic.replay import main as replay_main

    kwargs = dict(observe_neighbors=1, episode_seconds=1.0)
    env = make_vec_env(MultiQuadNavEnv, n_envs=1, env_kwargs=dict(n_drones=2, **kwargs))
    MultiCriticPPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1).learn(32).save(tmp_path / "model.zip")
    config = dict(env_id="quad_envs/MultiQuadNav-v0", n_drones=2, critic="multi", seed=0, env_kwargs=kwargs)
    (tmp_path / "config.json").write_text(json.dumps(config))
    main([str(tmp_path / "model.zip"), "--episodes", "1"])  # no --env, no --env-kwargs: (15 + 6) x 2 observations
    assert "at_target_rate" in capsys.readouterr().out
    assert saved_env(tmp_path / "model.zip") == ("quad_envs/MultiQuadNav-v0", dict(n_drones=2, **kwargs))
    replay_main([str(tmp_path / "model.zip"), "--png", str(tmp_path / "paths.png")])
    assert (tmp_path / "paths.png").stat().st_size > 0
    with pytest.raises(ValueError, match="pass --env"):
        main([str(tmp_path / "elsewhere" / "model.zip")])


def test_a_saved_env_is_evaluated_with_its_training_only_arguments_at_their_task_values(tmp_path):
    """A run trained with removal and head-on episodes is judged as the task is: episodes end at a collision and
    draw their targets as usual, unless the command line says otherwise."""

    import quad_envs  # noqa: F401
    from sb3_multicritic.tools.run_folders import env_of

    trained = dict(
        observe_neighbors=3, collision_mode="remove", swap_probability=0.8, collision_margin=0.06, proximity_penalty=2.0
    )
    config = dict(env_id="quad_envs/MultiQuadNav-v0", n_drones=4, critic="multi", seed=0, env_kwargs=trained)
    (tmp_path / "config.json").write_text(json.dumps(config))
    env_id, kwargs = env_of(tmp_path / "model.zip", None, {})
    assert env_id == "quad_envs/MultiQuadNav-v0"
    assert kwargs == dict(trained, n_drones=4, collision_mode="end", swap_probability=0.0, collision_margin=0.0)
    assert env_of(tmp_path / "model.zip", None, dict(collision_mode="remove"))[1]["collision_mode"] == "remove"
    assert env_of(tmp_path / "model.zip", "sb3_multicritic/MultiAgentGoal-v0", {})[1] == {}  # another id: nothing saved


def test_an_rl_zoo3_log_folder_gives_the_env_and_its_arguments(tmp_path, capsys):
    from sb3_multicritic.zoo.__main__ import main as zoo_main

    zoo_main(
        [
            "train",
            "--algo",
            "mcppo",
            "--env",
            "quad_envs/MultiQuadNav-v0",
            "-n",
            "128",
            "-f",
            str(tmp_path),
            "--eval-freq",
            "-1",
        ]
        + ["--env-kwargs", "n_drones:2", "episode_seconds:1.0"]  # merged into the entry's env_kwargs
        + ["-params", "n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1", "callback:[]"]
    )
    (model,) = tmp_path.glob("mcppo/*/*.zip")
    printed = capsys.readouterr().out
    evaluation = next(line for line in printed.splitlines() if line.startswith("eval_env_kwargs="))
    assert "'collision_mode': 'end'" in evaluation and "'swap_probability': 0.0" in evaluation  # the task's settings
    main([str(model), "--episodes", "1"])
    assert "at_target_rate" in capsys.readouterr().out
    env_id, env_kwargs = saved_env(model)
    entry = zoo_env_kwargs("quad_envs/MultiQuadNav-v0")
    assert entry and "episode_seconds" not in entry  # the merge is seen: the entry's keys and the command line's
    assert env_id == "quad_envs/MultiQuadNav-v0" and env_kwargs == {**entry, "n_drones": 2, "episode_seconds": 1.0}


def test_saved_vec_normalize_statistics_normalize_the_observations(tmp_path, capsys):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_multicritic.common.checkpoints import save_atomically
    from sb3_multicritic.tools.run_folders import load_model, vec_normalize_beside

    train_env = VecNormalize(
        make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=0, env_kwargs=dict(step_size=0.3)), norm_reward=False
    )
    model = MultiCriticPPO("MlpPolicy", train_env, n_steps=64, batch_size=64, seed=0).learn(2048)
    train_env.obs_rms.mean += 0.5  # statistics far from identity, so that using them or not shows
    save_atomically(model, tmp_path / "model.zip")
    loaded, statistics = load_model(tmp_path / "model.zip"), vec_normalize_beside(tmp_path / "model.zip")
    assert statistics is not None and np.array_equal(statistics.obs_rms.mean, train_env.obs_rms.mean)
    with_them = evaluate(loaded, MultiAgentGoalEnv(step_size=0.3), 5, seed=3, vec_normalize=statistics)
    without = evaluate(loaded, MultiAgentGoalEnv(step_size=0.3), 5, seed=3)
    assert with_them["aggregated_reward"] != pytest.approx(without["aggregated_reward"])
    # as the training's own VecNormalize env (frozen statistics) plays the same episodes
    reference = VecNormalize(make_vec_env(MultiAgentGoalEnv, n_envs=1, env_kwargs=dict(step_size=0.3)), norm_reward=False)
    reference.obs_rms, reference.training = statistics.obs_rms, False
    reference.seed(3)
    mean, _ = evaluate_policy(loaded, reference, n_eval_episodes=1, deterministic=True)
    assert sum(with_them["episode_returns"][0]) == pytest.approx(mean, rel=1e-5)
