"""The experiment grid: both backends, skipping and resuming, failures, and a report that matches the logs."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from sb3_multicritic.common import callbacks
from sb3_multicritic.common.policies import native_bfloat16
from sb3_multicritic.experiments import (
    RunSpec,
    collect,
    grid,
    markdown_tables,
    run_grid,
    summarize,
    write_report,
)
from sb3_multicritic.experiments.grid import _complete

# A few thousand steps per run: rollouts of 2 x 64 steps.
HYPERPARAMS = dict(n_envs=2, n_steps=64, batch_size=64, n_epochs=2)


def tiny_grid(timesteps: int = 512) -> list[RunSpec]:
    return grid(
        "quad_envs/MultiQuadNav-v0",
        [2],
        ["single", "multi"],
        seeds=2,
        timesteps=timesteps,
        hyperparams=HYPERPARAMS,
        eval_episodes=2,
    )


def by_hand_similarity(vector):
    vector = np.asarray(vector, dtype=float)
    cosine = vector.sum() / (np.linalg.norm(vector) * np.sqrt(len(vector)))
    return 1.0 - abs(1.0 - cosine)


@pytest.mark.parametrize("backend, num_threads", [("local", 2), ("ray", 1)])
def test_tiny_grid_runs_and_its_report_has_every_row(tmp_path, backend, num_threads):
    results = run_grid(tiny_grid(), tmp_path / "results", backend=backend, workers=2, num_threads=num_threads)
    assert [r["status"] for r in results] == ["done"] * 4
    runs = collect(tmp_path / "results")
    assert len(runs) == 4 and all(run["num_timesteps"] == 512 for run in runs)
    for run in runs:  # the metrics are the run's own evaluation episodes
        np.testing.assert_allclose(run["per_agent_return"], np.mean(run["episode_returns"], axis=0))
        assert run["aggregated_reward"] == pytest.approx(sum(run["per_agent_return"]))
        assert run["similarity"] == pytest.approx(by_hand_similarity(run["per_agent_return"]))
        assert run["wall_seconds"] > 0 and run["machine"]["cpus"] >= 1
        assert run["machine"]["torch_threads"] == num_threads  # what the worker trained with
    report = write_report(tmp_path / "results", tmp_path / "report").read_text()
    assert "4 runs; budget per run: 512 env steps; seeds 0..1 (2); deterministic evaluation over 2 episodes" in report
    assert '"n_steps": 64' in report and "- Machine (4 runs): " in report
    assert ("2 torch threads per run" in report) is (num_threads == 2)
    assert all(run["machine"]["native_bfloat16"] is native_bfloat16("cpu") for run in runs)
    assert ("no native bfloat16 (mixed_precision hidden layers in float32)" in report) is not native_bfloat16("cpu")
    for critic in ("single", "multi"):
        assert report.count(f"| quad_envs/MultiQuadNav-v0 | 2 | {critic} | 2 |") == 2  # in both tables
    assert "| quad_envs/MultiQuadNav-v0 | 2 | " in report.split("Welch")[1]
    assert (tmp_path / "report" / "figures" / "quad_envs-MultiQuadNav-v0_n2_reward.png").exists()


def _exact_mann_whitney_p(a, b):
    """The two-sided exact Mann-Whitney p-value by enumerating every split of the pooled values (no ties)."""
    import itertools

    pooled, n = list(a) + list(b), len(a)
    u = sum((x > y) + 0.5 * (x == y) for x in a for y in b)
    extreme = abs(u - n * len(b) / 2)
    splits = list(itertools.combinations(range(len(pooled)), n))
    count = 0
    for chosen in splits:
        first = [pooled[i] for i in chosen]
        second = [pooled[i] for i in range(len(pooled)) if i not in chosen]
        count += abs(sum((x > y) for x in first for y in second) - n * len(b) / 2) >= extreme - 1e-12
    return count / len(splits)


def test_summary_numbers_equal_a_hand_computation(tmp_path):

    run_grid(tiny_grid(), tmp_path, workers=2)
    runs = collect(tmp_path)
    summary = summarize(runs, tmp_path)
    tables = markdown_tables(summary)
    for critic in ("single", "multi"):
        cell_runs = [run for run in runs if run["critic"] == critic]
        values = np.array([run["aggregated_reward"] for run in cell_runs])
        sd = np.sqrt(((values - values.mean()) ** 2).sum() / (len(values) - 1))  # the sample SD
        similarities = np.array([by_hand_similarity(run["per_agent_return"]) for run in cell_runs])
        per_episode = [np.mean([by_hand_similarity(e) for e in run["episode_returns"]]) for run in cell_runs]
        cell = summary[("quad_envs/MultiQuadNav-v0", 2, critic)]
        assert cell["aggregated_reward"]["mean"] == pytest.approx(values.mean())
        assert cell["aggregated_reward"]["sd"] == pytest.approx(sd)
        assert cell["aggregated_reward"]["min"] == pytest.approx(values.min())
        assert cell["similarity"]["mean"] == pytest.approx(similarities.mean())
        assert cell["similarity_per_episode"]["mean"] == pytest.approx(np.mean(per_episode))
        assert f"| {values.mean():.4g} | {sd:.4g} | {values.min():.4g} | {values.max():.4g} |" in tables
        # The paper's metric: the training-time aggregated reward over the last tenth of each run's steps.
        last = []
        for run in cell_runs:
            rows = [
                row
                for row in csv.DictReader(
                    (tmp_path / RunSpec(**_spec_fields(run)).name / "logs/attempt_0/progress.csv").open()
                )
                if row.get("rollout/aggregated_reward")
            ]
            end = float(rows[-1]["time/total_timesteps"])
            tail = [float(r["rollout/aggregated_reward"]) for r in rows if float(r["time/total_timesteps"]) > 0.9 * end]
            last.append(np.mean(tail))
        assert cell["last_tenth"]["mean"] == pytest.approx(np.mean(last))
        assert cell["precisions"] == {"float32": 2}


def _spec_fields(run):
    return {key: run[key] for key in ("env_id", "n_drones", "critic", "seed", "timesteps")}


def test_the_ratio_interval_and_tests_equal_a_hand_computation():
    from scipy import stats

    from sb3_multicritic.experiments.report import bootstrap_ratio_interval, mann_whitney_p_value

    multi, single = [980.0, 1031.0, 1073.0, 1002.0, 955.0], [65.0, 72.0, 50.0, 81.0, 58.0]
    # The bootstrap as specified: default_rng(0) draws 10,000 resamples of multi's seeds, then 10,000 of single's.
    rng = np.random.default_rng(0)
    first = rng.integers(0, 5, (10_000, 5))
    second = rng.integers(0, 5, (10_000, 5))
    ratios = [np.mean(np.take(multi, i)) / np.mean(np.take(single, j)) for i, j in zip(first, second)]
    low, high = np.percentile(ratios, [2.5, 97.5])
    assert bootstrap_ratio_interval(multi, single) == pytest.approx((low, high), rel=1e-12)
    assert low < np.mean(multi) / np.mean(single) < high
    # Two samples that separate completely: the exact Mann-Whitney floor at 5 vs 5 is 2 / 252.
    assert mann_whitney_p_value(multi, single) == pytest.approx(_exact_mann_whitney_p(multi, single)) == pytest.approx(2 / 252)
    overlapping = [60.0, 90.0, 55.0, 100.0, 62.0]
    assert mann_whitney_p_value(overlapping, single) == pytest.approx(_exact_mann_whitney_p(overlapping, single))
    assert stats.ttest_ind(multi, single, equal_var=False).pvalue < 2 / 252  # Welch overstates what 5 seeds show


def test_the_report_refuses_to_pool_precisions_unless_told(tmp_path):
    run_grid(tiny_grid(), tmp_path, workers=2)
    second = sorted(tmp_path.glob("**/single/seed1/metrics.json"))[0]
    record = json.loads(second.read_text())
    record["precision"] = "bfloat16"
    second.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"1 cell\(s\) mix runs of different precision .*n = 2 single .*--pool-precisions"):
        write_report(tmp_path, tmp_path / "report")
    report = write_report(tmp_path, tmp_path / "report", pool_precisions=True).read_text()
    assert "**Precision pooled**" in report and "| bfloat16 1, float32 1 |" in report


def test_a_killed_grid_run_again_finishes_only_what_was_missing(tmp_path, monkeypatch):
    specs = tiny_grid()
    original = callbacks.InfoRatesCallback._on_step
    calls = {"n": 0}

    def killed_half_way(self):
        if self.model.num_timesteps >= 300 and "multi/seed0" in str(self.logger.dir):
            raise KeyboardInterrupt  # the grid is killed in the middle of the second run
        calls["n"] += 1
        return original(self)

    monkeypatch.setattr(callbacks.InfoRatesCallback, "_on_step", killed_half_way)
    with pytest.raises(KeyboardInterrupt):
        run_grid(specs, tmp_path, workers=1)
    monkeypatch.setattr(callbacks.InfoRatesCallback, "_on_step", original)
    interrupted = tmp_path / specs[1].name
    assert (interrupted / "checkpoint.zip").exists() and not (interrupted / "metrics.json").exists()

    results = run_grid(specs, tmp_path, workers=1)
    assert [r["status"] for r in results] == ["skipped", "resumed", "done", "done"]
    resumed = json.loads((interrupted / "metrics.json").read_text())
    assert resumed["num_timesteps"] == 512  # the same as the uninterrupted runs
    assert len(list((interrupted / "logs").glob("attempt_*"))) == 2
    assert [r["status"] for r in run_grid(specs, tmp_path, workers=1)] == ["skipped"] * 4

    # killed after writing metrics.json, before discarding the checkpoint: the rerun keeps the run, drops the checkpoint
    stale = tmp_path / specs[0].name / "checkpoint.zip"
    stale.write_bytes((stale.parent / "model.zip").read_bytes())
    assert [r["status"] for r in run_grid(specs, tmp_path, workers=1)] == ["skipped"] * 4
    assert not stale.exists() and (stale.parent / "model.zip").exists()


def test_a_grid_from_committed_result_files_runs_only_the_missing_cells(tmp_path):
    """Results from another machine (config.json, metrics.json and progress.csv only): only what is missing runs."""
    import shutil

    specs = tiny_grid()
    other_machine = tmp_path / "other"
    run_grid(specs[:2], other_machine, workers=1)
    committed = tmp_path / "committed"
    for spec in specs[:2]:
        for path in (other_machine / spec.name).rglob("*"):
            if path.name in ("config.json", "metrics.json", "progress.csv"):
                target = committed / path.relative_to(other_machine)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(path, target)
    assert not list(committed.rglob("*.zip"))

    results = run_grid(specs, committed, workers=1)
    assert [r["status"] for r in results] == ["skipped", "skipped", "done", "done"]
    assert not (committed / specs[0].name / "model.zip").exists()  # nothing of the committed runs trained again
    report = write_report(committed, tmp_path / "report", title="a tiny grid").read_text()
    assert report.startswith("# Results: a tiny grid\n")
    assert "4 runs; budget per run: 512 env steps" in report and "Runs not in the tables" not in report
    for critic in ("single", "multi"):
        assert report.count(f"| quad_envs/MultiQuadNav-v0 | 2 | {critic} | 2 |") == 2  # both seeds, both tables
    assert (tmp_path / "report" / "figures" / "quad_envs-MultiQuadNav-v0_n2_reward.png").exists()


def test_a_grid_with_a_larger_budget_goes_on_from_the_final_models_and_refuses_a_smaller_one(tmp_path):
    """Complete runs of a smaller budget go on from their model.zip to the new one (a new attempt's log); without
    the model (results from another machine) the run fails naming it; a smaller budget stops the grid before any run."""
    run_grid(tiny_grid(256)[:2], tmp_path, workers=1)
    (tmp_path / tiny_grid()[1].name / "model.zip").unlink()  # as if its files came from another machine
    results = run_grid(tiny_grid(512)[:2], tmp_path, workers=1)
    assert [r["status"] for r in results] == ["resumed", "failed"]
    assert "budget of 256 steps (metrics.json) and its model.zip is not here to go on to 512" in results[1]["error"]
    extended = tmp_path / tiny_grid()[0].name
    metrics = json.loads((extended / "metrics.json").read_text())
    assert metrics["timesteps"] == 512 and metrics["num_timesteps"] == 512
    assert len(list((extended / "logs").glob("attempt_*/progress.csv"))) == 2 and not (extended / "checkpoint.zip").exists()
    assert [r["status"] for r in run_grid(tiny_grid(512)[:1], tmp_path, workers=1)] == ["skipped"]
    with pytest.raises(ValueError, match="trained with a budget of 512 steps, more than this grid's 256"):
        run_grid(tiny_grid(256)[:1], tmp_path, workers=1)


@pytest.mark.parametrize(
    ("group", "key", "value", "message"),
    [
        ("hyperparams", "n_epochs", 5, "trained with hyperparams n_epochs=5, this grid asks for 2"),
        ("env_kwargs", "collision_margin", 0.06, "trained with env_kwargs collision_margin=0.06, this grid asks for None"),
        ("hyperparams", "info_keys", ["is_success"], None),  # the info dicts: the same learning
    ],
)
def test_a_grid_over_runs_of_another_recipe_stops_before_any_run(tmp_path, group, key, value, message):
    """A changed hyperparameter file over earlier results (their config.json) is refused, naming the setting."""
    from dataclasses import asdict

    specs = tiny_grid()
    folder = tmp_path / specs[0].name
    folder.mkdir(parents=True)
    config = json.loads(json.dumps(asdict(specs[0])))
    config[group][key] = value
    (folder / "config.json").write_text(json.dumps(config))
    if message is None:
        assert not _complete(folder, specs[0])
        return
    with pytest.raises(ValueError, match=f"{message} .*use another --root"):
        run_grid(specs, tmp_path, workers=1)
    assert not (tmp_path / specs[1].name).exists()


def test_the_report_says_which_learning_curves_flattened(tmp_path):
    """A curve that rises to a plateau early is flat at the end; one that rises linearly is not."""
    from sb3_multicritic.experiments.report import plateau_lines

    steps = np.arange(1, 101) * 1000.0
    curves = dict(single=np.minimum(steps / 20_000.0, 1.0) * 50.0, multi=steps / 1000.0)  # plateau at 20%; linear
    runs = []
    for critic, values in curves.items():
        run = dict(env_id="quad_envs/MultiQuadNav-v0", n_drones=4, critic=critic, seed=0, timesteps=100_000)
        folder = tmp_path / RunSpec(**run).name / "logs" / "attempt_0"
        folder.mkdir(parents=True)
        rows = ["time/total_timesteps,rollout/aggregated_reward", *(f"{t},{v}" for t, v in zip(steps, values))]
        (folder / "progress.csv").write_text("\n".join(rows) + "\n")
        runs.append(run)
    table = "\n".join(plateau_lines(tmp_path, runs))
    assert "| quad_envs/MultiQuadNav-v0 | 4 | single | 50 | 50 | +0 | +36.25 | 1 of 1 seeds |" in table
    assert "| quad_envs/MultiQuadNav-v0 | 4 | multi | 95.5 | 85.5 | +10 | +90 | 0 of 1 seeds |" in table


def test_a_failed_run_is_reported_and_the_others_go_on(tmp_path):
    broken = {**HYPERPARAMS, "n_stepz": 64}  # MultiCriticPPO refuses it when the run builds its model
    specs = [RunSpec("quad_envs/MultiQuadNav-v0", 2, "multi", 0, 256, broken, 1), *tiny_grid(256)[:1]]
    results = run_grid(specs, tmp_path, workers=1)
    assert results[0]["status"] == "failed" and "n_stepz" in (tmp_path / specs[0].name / "error.txt").read_text()
    assert results[1]["status"] == "done"
    report = write_report(tmp_path, tmp_path / "report").read_text()
    runs_left_out = report.split("## Runs not in the tables")[1].split("## Tables")[0]
    assert f"- `{specs[0].name}`: failed: " in runs_left_out and "n_stepz" in runs_left_out
    assert specs[1].name not in runs_left_out


@pytest.mark.parametrize(
    "env_id, env_kwargs, message",
    [
        ("NoSuchEnv-v0", {}, "NoSuchEnv"),
        ("quad_envs/MultiQuadNav-v0", {"n_agent": 3}, "quad_envs/MultiQuadNav-v0 takes no argument 'n_agent'"),
        ("quad_envs/MultiQuadNav-v0", {"safety_radius": 5.0}, "safety_radius"),  # no room for the drones
    ],
)
def test_a_grid_whose_env_cannot_be_built_stops_before_any_run(tmp_path, env_id, env_kwargs, message):
    specs = [*tiny_grid(256)[:1], RunSpec(env_id, 2, "multi", 0, 256, HYPERPARAMS, 1, env_kwargs)]
    with pytest.raises(Exception, match=message):
        run_grid(specs, tmp_path / "root", workers=1)
    assert not (tmp_path / "root").exists()


def test_the_env_arguments_and_callbacks_of_a_grid_reach_its_runs_and_its_report(tmp_path):
    from sb3_multicritic import MultiCriticPPO

    warm_start = [
        {"sb3_multicritic.common.callbacks.BehaviorCloningCallback": dict(expert_steps=64, n_epochs=2, log_std=-2.0)}
    ]
    specs = grid(
        "quad_envs/MultiQuadNav-v0",
        [2],
        ["multi"],
        seeds=1,
        timesteps=128,
        hyperparams={**HYPERPARAMS, "callback": warm_start},
        eval_episodes=1,
        env_kwargs=dict(observe_neighbors=1),
    )
    assert run_grid(specs, tmp_path, workers=1)[0]["status"] == "done"
    model = MultiCriticPPO.load(tmp_path / specs[0].name / "model.zip")
    assert model.observation_space.shape == ((15 + 6) * 2,)  # trained on the env with one observed neighbour
    assert model.policy.log_std.detach().numpy() == pytest.approx(-2.0, abs=0.05)  # the warm start ran (then 2 updates)
    assert json.loads((tmp_path / specs[0].name / "config.json").read_text())["env_kwargs"] == dict(observe_neighbors=1)
    report = write_report(tmp_path, tmp_path / "report").read_text()
    assert '- Env arguments besides the number of drones: `{"observe_neighbors": 1}`.' in report


def test_zoo_entry_env_kwargs_and_policy_kwargs_expression(tmp_path, monkeypatch):
    import sb3_multicritic.zoo.entry
    from sb3_multicritic.common.callbacks import BehaviorCloningCallback
    from sb3_multicritic.zoo.entry import pop_callbacks, zoo_env_kwargs, zoo_hyperparams

    config = tmp_path / "mcppo.yml"
    config.write_text(
        "quad_envs/MultiQuadNav-v0:\n  n_envs: 2\n  n_timesteps: 1000\n  gamma: 0.99\n  critic: multi\n"
        "  env_kwargs:\n    collision_penalty: 30.0\n"
        '  policy_kwargs: "dict(net_arch=dict(pi=[32, 32], vf=[16]), activation_fn=nn.ReLU)"\n'
        "  learning_rate: lin_0.001\n"
        "  callback:\n    - sb3_multicritic.common.callbacks.BehaviorCloningCallback:\n        expert_steps: 64\n"
        "quad_envs/Arm-v0:\n  clip_range: exp_0.2\n"
    )
    monkeypatch.setattr(sb3_multicritic.zoo.entry, "default_config", lambda algo: config)
    hyperparams = zoo_hyperparams("quad_envs/MultiQuadNav-v0")
    schedule = hyperparams.pop("learning_rate")
    assert [schedule(progress_remaining) for progress_remaining in (1.0, 0.25, 0.0)] == pytest.approx([1e-3, 2.5e-4, 0.0])
    with pytest.raises(ValueError, match=r"quad_envs/Arm-v0: clip_range='exp_0.2'; expected a number or 'lin_<number>'"):
        zoo_hyperparams("quad_envs/Arm-v0")
    assert zoo_env_kwargs("quad_envs/MultiQuadNav-v0") == dict(collision_penalty=30.0)
    assert zoo_env_kwargs("quad_envs/QuadHover-v0") == {} and zoo_hyperparams("quad_envs/QuadHover-v0") == {}
    import torch as th

    (callback,) = pop_callbacks(hyperparams)
    assert isinstance(callback, BehaviorCloningCallback) and callback.expert_steps == 64
    assert hyperparams == dict(
        n_envs=2, gamma=0.99, policy_kwargs=dict(net_arch=dict(pi=[32, 32], vf=[16]), activation_fn=th.nn.ReLU)
    )
    assert "callback" not in grid("quad_envs/MultiQuadNav-v0", [2], ["multi"], 1, 100, from_scratch=True)[0].hyperparams
    assert "callback" in grid("quad_envs/MultiQuadNav-v0", [2], ["multi"], 1, 100)[0].hyperparams


def test_bad_backend(tmp_path):
    with pytest.raises(ValueError, match="Unknown backend 'slurm'"):
        run_grid([], tmp_path, backend="slurm")


def _cell(values):
    values = np.asarray(values, dtype=float)
    sd = values.std(ddof=1) if len(values) > 1 else np.nan
    stats = dict(mean=values.mean(), sd=sd, min=values.min(), max=values.max(), values=values.tolist())
    return dict(
        aggregated_reward=stats,
        last_tenth=stats,
        similarity=stats,
        similarity_per_episode=stats,
        seeds=len(values),
        iterations=5,
        success_rate=0.5,
        collision_rate=0.1,
        at_target_rate=0.6,
        precisions={"float32": len(values)},
        machines={"cpu": len(values)},
    )


def test_every_arm_against_single_and_multi_rows_difference_ratio_interval_and_tests():
    from sb3_multicritic.experiments.report import bootstrap_ratio_interval, mann_whitney_p_value, welch_p_value

    summary = {
        ("E", 2, "multi"): _cell([12.0, 14.0, 16.0]),
        ("E", 2, "hybrid"): _cell([10.0, 11.0, 15.0]),
        ("E", 2, "single"): _cell([9.0, 10.0, 11.0]),
        ("E", 4, "multi"): _cell([3.0, 5.0]),
        ("E", 4, "single"): _cell([-2.0, -4.0]),
    }
    tables = markdown_tables(summary)
    multi = tables.split("### multi / single")[1].split("###")[0]
    hybrid = tables.split("### hybrid / single")[1].split("###")[0]
    low, high = bootstrap_ratio_interval([12.0, 14.0, 16.0], [9.0, 10.0, 11.0])
    welch = welch_p_value([12.0, 14.0, 16.0], [9.0, 10.0, 11.0])
    u = mann_whitney_p_value([12.0, 14.0, 16.0], [9.0, 10.0, 11.0])
    assert f"| E | 2 | 14 | 10 | 4 | 1.40 | {low:.2f} to {high:.2f} | {welch:.3g} | {u:.3g} |" in multi
    assert "| E | 4 | 4 | -3 | 7 | n/a | n/a |" in multi  # no ratio of a negative mean
    assert hybrid.count("| E |") == 1 and "| E | 2 | 12 | 10 | 2 | 1.20 |" in hybrid
    assert "### multi / hybrid" in tables and "### shared / single" not in tables  # only arms that ran
    one_seed = markdown_tables({("E", 5, "multi"): _cell([8.0]), ("E", 5, "single"): _cell([4.0, 6.0])})
    assert "| E | 5 | 8 | 5 | 3 | 1.60 |" in one_seed and "| n/a (one seed) |" in one_seed  # no test of a single value
    assert "| E | 5 | multi | 1 | 8 | n/a | 8 | 8 | 8 | n/a | 5 |" in one_seed  # no SD of a single value either
    navigation = {
        ("quad_envs/MultiQuadNav-v0", 4, critic): _cell(values)
        for critic, values in (("multi", [3.0, 5.0]), ("single", [1.0, 3.0]))
    }
    row = markdown_tables(navigation).split("### multi / single")[1].splitlines()[4]
    assert row.startswith("| quad_envs/MultiQuadNav-v0 | 4 | 4 | 2 | 2 | 2.00 |") and row.endswith(" 1.22 |")  # the paper's


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--seeds", "0"], "--seeds must be positive integers, got 0"),
        (["--timesteps", "-5"], "--timesteps must be positive integers, got -5"),
        (["--workers", "0"], "--workers must be positive integers, got 0"),
        (["--num-threads", "0"], "--num-threads must be positive integers, got 0"),
        (["--n-drones", "2", "0"], "--n-drones must be positive integers, got 0"),
    ],
)
def test_grid_command_refuses_counts_below_one_before_any_work(tmp_path, capsys, arguments, message):
    from sb3_multicritic.experiments.__main__ import main

    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--root", str(tmp_path / "grid"), *arguments])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].endswith(message)
    assert not (tmp_path / "grid").exists()


def _shipped_entry_with(tmp_path, monkeypatch, **keys):
    """The shipped navigation entry plus ``keys`` (a key given None: removed), as the config the grid and the main
    command read."""
    import yaml

    import sb3_multicritic.zoo.entry

    entries = yaml.safe_load(sb3_multicritic.zoo.default_config("mcppo").read_text())
    entry = entries["quad_envs/MultiQuadNav-v0"]
    entry.update(keys)
    for key in [key for key, value in keys.items() if value is None]:
        del entry[key]
    config = tmp_path / "mcppo.yml"
    config.write_text(yaml.safe_dump(entries))
    monkeypatch.setattr(sb3_multicritic.zoo.entry, "default_config", lambda algo: config)


def test_a_normalize_entry_trains_and_is_evaluated_with_vec_normalize(tmp_path, monkeypatch):
    from sb3_multicritic import MultiCriticPPO
    from sb3_multicritic.common.evaluation import evaluate
    from sb3_multicritic.common.vec_env import make_env
    from sb3_multicritic.tools.run_folders import vec_normalize_beside
    from sb3_multicritic.zoo.entry import zoo_hyperparams

    _shipped_entry_with(tmp_path, monkeypatch, normalize="dict(norm_obs=True, norm_reward=False)")
    hyperparams = {**zoo_hyperparams("quad_envs/MultiQuadNav-v0"), **HYPERPARAMS, "callback": []}
    assert hyperparams["normalize"] == dict(norm_obs=True, norm_reward=False)
    (spec,) = grid("quad_envs/MultiQuadNav-v0", [2], ["multi"], 1, 256, hyperparams=hyperparams, eval_episodes=2)
    assert run_grid([spec], tmp_path / "root", workers=1)[0]["status"] == "done"
    folder = tmp_path / "root" / spec.name
    statistics = vec_normalize_beside(folder / "model.zip")
    assert statistics is not None and statistics.obs_rms.count > 256  # updated by the training's observations
    model, metrics = MultiCriticPPO.load(folder / "model.zip"), json.loads((folder / "metrics.json").read_text())
    env = make_env(spec.env_id, {**spec.env_kwargs, "n_drones": 2}).unwrapped
    seed = 1_000_000 + 1000 * spec.seed
    again = evaluate(model, env, 2, seed=seed, vec_normalize=statistics)
    assert again["episode_returns"] == metrics["episode_returns"]  # the grid evaluated with the saved statistics
    assert evaluate(model, env, 2, seed=seed)["episode_returns"] != metrics["episode_returns"]


def test_the_main_command_trains_a_normalize_entry_with_vec_normalize(tmp_path, monkeypatch):
    from sb3_multicritic.__main__ import main

    _shipped_entry_with(tmp_path, monkeypatch, normalize="dict(norm_obs=True, norm_reward=False)")
    output = tmp_path / "out"
    main(["--timesteps", "256", "--n-envs", "1", "--n-drones", "2", "--expert-steps", "64", "--output", str(output)])
    assert (output / "model_vecnormalize.pkl").is_file() and (output / "replay.gif").is_file()


@pytest.mark.parametrize(
    "key, value", [("frame_stack", 2), ("vec_env_wrapper", "stable_baselines3.common.vec_env.VecMonitor")]
)
def test_keys_only_the_launcher_applies_are_refused_not_dropped(tmp_path, monkeypatch, key, value):
    from sb3_multicritic.zoo.entry import zoo_hyperparams

    _shipped_entry_with(tmp_path, monkeypatch, **{key: value})
    with pytest.raises(ValueError, match=f"{key} is applied by the zoo launcher"):
        zoo_hyperparams("quad_envs/MultiQuadNav-v0")


def test_env_wrapper_monitor_kwargs_and_normalize_reach_the_runs_as_in_rl_zoo3(tmp_path, monkeypatch):
    """rl_zoo3's keys the grid honours: every env wrapped (training and evaluation), the Monitor's info keywords
    logged, VecNormalize with the algorithm's discount; the batched env refuses wrappers of single envs."""
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_multicritic import MultiCriticPPO
    from sb3_multicritic.common.vec_env import make_env
    from sb3_multicritic.zoo.entry import training_setup, zoo_hyperparams

    _shipped_entry_with(
        tmp_path,
        monkeypatch,
        env_wrapper=[{"rl_zoo3.wrappers.TimeFeatureWrapper": dict(max_steps=240)}],
        monitor_kwargs="dict(info_keywords=('is_success',))",
        normalize="dict(norm_obs=True, norm_reward=False)",  # a multi critic needs its rewards unscaled
        gamma=0.97,
        vectorization_mode="sync",
        info_keys=None,  # the batched env's
    )
    # a joint actor: the time feature is no drone's, so the observation no longer splits into drone slots
    hyperparams = {**zoo_hyperparams("quad_envs/MultiQuadNav-v0"), **HYPERPARAMS, "callback": [], "policy_kwargs": {}}
    model_kwargs, setup = training_setup(hyperparams)
    assert setup.normalize == dict(norm_obs=True, norm_reward=False, gamma=0.97) and setup.monitor_kwargs == dict(
        info_keywords=("is_success",)
    )
    assert "env_wrapper" not in model_kwargs and model_kwargs["gamma"] == 0.97
    env = setup.make_vec_env("quad_envs/MultiQuadNav-v0", 0, {"n_drones": 2})
    assert isinstance(env, VecNormalize) and env.gamma == 0.97 and env.observation_space.shape == (31,)  # 30 + time
    assert env.reset().shape == (HYPERPARAMS["n_envs"], 31)

    (spec,) = grid("quad_envs/MultiQuadNav-v0", [2], ["multi"], 1, 256, hyperparams=hyperparams, eval_episodes=2)
    assert run_grid([spec], tmp_path / "root", workers=1)[0]["status"] == "done"
    folder = tmp_path / "root" / spec.name
    unwrapped_size = make_env(spec.env_id, {**spec.env_kwargs, "n_drones": 2}).observation_space.shape[0]
    assert MultiCriticPPO.load(folder / "model.zip").observation_space.shape == (unwrapped_size + 1,)
    assert len(json.loads((folder / "metrics.json").read_text())["episode_returns"]) == 2  # on a wrapped env
    with pytest.raises(ValueError, match="vectorization_mode='vector_entry_point' steps .* no single envs for an env_wrapper"):
        training_setup({**hyperparams, "vectorization_mode": "vector_entry_point"})[1].make_vec_env(
            "quad_envs/MultiQuadNav-v0", 0, {"n_drones": 2}
        )


def test_a_grid_takes_its_defaults_from_another_hyperparameter_file(tmp_path):
    from pathlib import Path

    scratch = Path(__file__).resolve().parents[1] / "zoo_configs" / "mcppo_from_scratch.yml"
    (spec,) = grid("quad_envs/MultiQuadNav-v0", [2], ["single"], 1, 100, config=scratch)
    assert spec.hyperparams["bound_coef"] == 0.1 and "callback" not in spec.hyperparams
    assert spec.env_kwargs["swap_probability"] == 0.8 and spec.env_kwargs["collision_mode"] == "remove"
    with pytest.raises(FileNotFoundError, match="No hyperparameter file at"):
        grid("quad_envs/MultiQuadNav-v0", [2], ["single"], 1, 100, config=tmp_path / "missing.yml")


def test_the_grid_checks_its_hyperparameter_file_as_the_launcher_does(tmp_path, monkeypatch):
    from sb3_multicritic.zoo.entry import zoo_hyperparams

    _shipped_entry_with(tmp_path, monkeypatch, n_stepz=64)
    with pytest.raises(ValueError, match="quad_envs/MultiQuadNav-v0: unknown key 'n_stepz'; expected an argument of"):
        zoo_hyperparams("quad_envs/MultiQuadNav-v0")


def test_a_grid_overrides_keys_of_its_entry_and_checks_them_as_the_file_s(tmp_path):
    from sb3_multicritic.experiments.__main__ import main
    from sb3_multicritic.zoo.entry import zoo_env_kwargs

    env_id = "quad_envs/MultiQuadNav-v0"
    (spec,) = grid(env_id, [2], ["single"], 1, 100, config="mcppo_from_scratch", overrides={"ratio": "per_dim", "n_epochs": 3})
    assert spec.hyperparams["ratio"] == "per_dim" and spec.hyperparams["n_epochs"] == 3
    assert spec.hyperparams["bound_coef"] == 0.1 and spec.env_kwargs["swap_probability"] == 0.8  # the rest: the entry's
    (spec,) = grid(env_id, [2], ["single"], 1, 100, config="mcppo_from_scratch", overrides={"env_kwargs": {"wind": "gusts"}})
    entry = zoo_env_kwargs(env_id, "mcppo_from_scratch")
    assert "wind" not in entry and spec.env_kwargs == {**entry, "wind": "gusts"}  # merged into the entry's
    neighbours = {"env_kwargs": {"observe_neighbors": 1}}
    (spec,) = grid(env_id, [2], ["single"], 1, 100, config="mcppo_from_scratch", overrides=neighbours)
    assert spec.env_kwargs == {**entry, "observe_neighbors": 1}  # a key given wins
    for overrides, match in [
        ({"ratoi": "per_dim"}, r"with the overrides \['ratoi'\]: quad_envs/MultiQuadNav-v0: unknown key 'ratoi'"),
        ({"ratio": "per_step"}, r"ratio='per_step', expected one of \('joint', 'per_agent', 'per_dim'\)"),
        ({"n_epochs": 2.5}, "n_epochs=2.5 has type float, expected int"),
        ({"critic": "multi"}, "the grid sets critic itself .* use --critics"),
    ]:
        with pytest.raises(ValueError, match=match):
            grid(env_id, [2], ["single"], 1, 100, config="mcppo_from_scratch", overrides=overrides)
    argv = ["run", "--profile", "quick", "--root", str(tmp_path / "grid"), "--n-drones", "2", "--seeds", "1"]
    with pytest.raises(ValueError, match="unknown key 'n_stepz'"):
        main([*argv, "--hyperparams", "n_stepz:64"])
    with pytest.raises(ValueError, match="--hyperparams expects key:value pairs, got 'n_steps'"):
        main([*argv, "--hyperparams", "n_steps"])
    assert not (tmp_path / "grid").exists()


def test_the_report_regenerates_the_same_tables_from_the_thinned_logs(tmp_path):
    from sb3_multicritic.experiments.report import thin_logs
    from sb3_multicritic.tools.run_folders import progress_rows

    run_grid(tiny_grid(timesteps=2560), tmp_path / "runs", workers=2)  # 10 rollouts: the plateau table has its rows
    root = tmp_path / "runs"
    full = {run.relative_to(root): progress_rows(run) for run in root.glob("*/n2/*/seed*")}
    before = write_report(tmp_path / "runs", tmp_path / "before").read_text()
    assert "| quad_envs/MultiQuadNav-v0 | 2 | single |" in before.split("Learning curves")[1]
    thinned = thin_logs(tmp_path / "runs", train_every=3)
    assert len(thinned) == 4 and not list((tmp_path / "runs").glob("**/progress.csv"))
    assert all(path.name == "progress.csv.gz" for path in thinned)
    assert write_report(tmp_path / "runs", tmp_path / "after").read_text() == before
    for name, rows in full.items():
        lean = progress_rows(root / name)
        assert len(rows) >= 10 and len(lean) == len(rows)
        for index, (row, kept) in enumerate(zip(rows, lean)):
            assert {k: v for k, v in row.items() if not k.startswith("train/")} == {
                k: v for k, v in kept.items() if not k.startswith("train/")
            }  # every row of the steps and rollout/* columns, as logged
            assert (kept == row) if index % 3 == 0 or index == len(rows) - 1 else not any(k.startswith("train/") for k in kept)


def test_a_grid_takes_one_hyperparameter_file_per_critic(tmp_path, capsys):
    from sb3_multicritic.experiments.__main__ import main

    env_id = "quad_envs/MultiQuadNav-v0"
    files = {}
    for critic, epochs in (("single", 3), ("multi", 7)):
        files[critic] = tmp_path / f"fair_{critic}.yml"
        files[critic].write_text(f"{env_id}:\n  n_epochs: {epochs}\n  env_kwargs:\n    observe_neighbors: 1\n")
    specs = grid(env_id, [2], ["single", "multi"], 1, 100, config=files)
    assert {spec.critic: spec.hyperparams["n_epochs"] for spec in specs} == {"single": 3, "multi": 7}
    assert all(spec.env_kwargs == {"observe_neighbors": 1} for spec in specs)
    with pytest.raises(ValueError, match=r"one for every critic of the grid: none for \['hybrid'\]"):
        grid(env_id, [2], ["single", "multi", "hybrid"], 1, 100, config=files)
    with pytest.raises(SystemExit):
        main(["run", "--root", str(tmp_path / "r"), "--conf-file", f"solo={files['single']}", "--seeds", "1"])
    assert "--conf-file takes one file or CRITIC=FILE pairs" in capsys.readouterr().err


def test_the_value_quality_table_of_fleets_that_change_equals_a_hand_computation(tmp_path):
    from sb3_multicritic.experiments.report import join_quality_lines

    steps = np.arange(1, 21) * 1000.0
    rng = np.random.default_rng(0)
    runs, by_hand = [], {}
    for seed in (0, 1):
        run = dict(env_id="quad_envs/MultiQuadNav-v0", n_drones=2, critic="hybrid", seed=seed, timesteps=20_000)
        run["env_kwargs"] = dict(fixed_drones=1, join_window=[0.0, 4.0])
        folder = tmp_path / RunSpec(**run).name / "logs" / "attempt_0"
        run.update(aggregated_reward=100.0 * (seed + 1), mean_present=1.5 + seed)
        folder.mkdir(parents=True)
        heads, drift = rng.uniform(-1, 1, (20, 2)), rng.uniform(0, 1, 20)
        header = "time/total_timesteps,train/join_explained_variance_0,train/join_explained_variance_1,"
        header += "train/join_explained_variance,train/absent_value_drift"
        rows = [f"{t},{h0},{h1},{(h0 + h1) / 2},{d}" for t, (h0, h1), d in zip(steps, heads, drift)]
        (folder / "progress.csv").write_text("\n".join([header, *rows]) + "\n")
        runs.append(run)
        tail = steps > 0.9 * steps[-1]  # the last tenth: the last 2 rows
        by_hand[seed] = (heads[tail].mean(), heads[tail].mean(axis=0), drift[tail].mean())
    single = dict(env_id="quad_envs/MultiQuadNav-v0", n_drones=2, critic="single", seed=0, timesteps=20_000)
    runs.append({**single, "env_kwargs": dict(hold_seconds=2.0), "aggregated_reward": 90.0, "mean_present": 1.8})
    table = "\n".join(join_quality_lines(tmp_path, runs))
    reward = np.array([100.0 / 1.5, 200.0 / 2.5])
    quality = np.array([by_hand[s][0] for s in (0, 1)])
    heads = np.mean([by_hand[s][1] for s in (0, 1)], axis=0)
    drift = np.array([by_hand[s][2] for s in (0, 1)])
    row = (
        f"| quad_envs/MultiQuadNav-v0 | 2 | hybrid | 2 | {reward.mean():.3f} ± {reward.std(ddof=1):.3f} | "
        f"{quality.mean():.3f} ± {quality.std(ddof=1):.3f} | "
        f"{heads.min():.3f} | {heads.max():.3f} | {drift.mean():.3f} ± {drift.std(ddof=1):.3f} |"
    )
    assert row in table
    assert f"| quad_envs/MultiQuadNav-v0 | 2 | single | 1 | {90 / 1.8:.3f} | n/a | n/a | n/a | n/a |" in table  # no log
    assert join_quality_lines(tmp_path, runs[2:]) == []  # without a run of several value heads: no table
    fixed = [{**run, "env_kwargs": dict(collision_mode="remove", join_steps=[0, 0])} for run in runs]
    assert join_quality_lines(tmp_path, fixed) == []  # a fixed fleet's logs have the key too, but no drone joins late


def test_the_fair_profiles_take_each_critic_s_tuned_entry_and_the_joint_actor_overrides_it(tmp_path, monkeypatch):
    from sb3_multicritic.experiments.grid import PROFILES
    from sb3_multicritic.zoo import entry

    base = Path(entry.default_config("mcppo_from_scratch")).read_text()
    for critic, lr in (("single", "1e-4"), ("hybrid", "2e-4"), ("multi", "3e-4"), ("shared", "4e-4")):
        (tmp_path / f"fair_{critic}.yml").write_text(
            base.replace("learning_rate: !!float 3e-4", f"learning_rate: !!float {lr}")
        )
    monkeypatch.setattr(entry, "CONFIG_DIRS", [tmp_path, *entry.CONFIG_DIRS])
    fair = grid(**PROFILES["fair"])
    assert len(fair) == 3 * 4 * 8 and {spec.timesteps for spec in fair} == {6_000_000}
    rates = {spec.critic: spec.hyperparams["learning_rate"] for spec in fair}
    assert rates == dict(single=1e-4, hybrid=2e-4, multi=3e-4, shared=4e-4)  # each arm its own file
    settings = dict(PROFILES["fair-joint-actor"])
    overrides = settings.pop("overrides")
    joint = grid(**settings, overrides=overrides)
    assert len(joint) == 2 * 3 * 5 and {spec.critic for spec in joint} == {"single", "hybrid", "multi"}
    assert {(spec.n_drones, spec.timesteps) for spec in joint} == {(4, 20_000_000), (7, 6_000_000)}
    assert all(spec.hyperparams["policy_kwargs"]["shared_actor"] is False for spec in joint), joint[0].hyperparams
    assert all(spec.hyperparams["policy_kwargs"]["shared_actor"] is True for spec in fair)
    assert all(spec.hyperparams["policy_kwargs"]["fast_tanh"] is True for spec in [*fair, *joint])
    assert {spec.critic: spec.hyperparams["learning_rate"] for spec in joint} == dict(single=1e-4, hybrid=2e-4, multi=3e-4)


def test_the_cost_table_equals_a_hand_computation(tmp_path):
    from sb3_multicritic.experiments.report import cost_lines

    # per run and attempt the logged (steps, elapsed seconds); multi seed 1 resumed once and was stopped for an hour
    logs = {
        ("multi", 0): [[(1000, 10.0), (4000, 40.0), (7000, 70.0), (10000, 100.0)]],  # 100 steps/s
        ("multi", 1): [[(1000, 20.0), (4000, 80.0), (7000, 140.0)], [(8000, 20.0), (9000, 3640.0), (12000, 3700.0)]],
        ("single", 0): [[(1000, 5.0), (13000, 65.0), (25000, 125.0)]],  # 200 steps/s
    }  # multi seed 1: 50 steps/s, resumed once, stopped for an hour (the window from 20 s to 3640 s: one rate of 0.3)
    runs = []
    for (critic, seed), attempts in logs.items():
        run = dict(env_id="quad_envs/MultiQuadNav-v0", n_drones=4, critic=critic, seed=seed, timesteps=3000)
        for index, rows in enumerate(attempts):
            folder = tmp_path / RunSpec(**run).name / "logs" / f"attempt_{index}"
            folder.mkdir(parents=True)
            text = "time/total_timesteps,time/time_elapsed\n" + "".join(f"{t},{e}\n" for t, e in rows)
            (folder / "progress.csv").write_text(text)
        machine = dict(torch_threads=2) if critic == "single" else {}  # multi's runs predate the record: one core
        runs.append({**run, "num_timesteps": attempts[-1][-1][0], "machine": machine})
    table = "\n".join(cost_lines(tmp_path, runs))
    multi_hours = (10000 / 100 + 12000 / 50) / 3600  # each run's steps at its median rate: the hour stopped not counted
    assert f"| quad_envs/MultiQuadNav-v0 | 4 | multi | 2 | {multi_hours:.2f} | {np.median([100, 50]):,.0f} |" in table
    assert f"| quad_envs/MultiQuadNav-v0 | 4 | single | 1 | {2 * 25000 / 200 / 3600:.2f} | 200 |" in table  # 2 cores
    assert table.index("| single |") < table.index("| multi |")  # the report's order of the arms
    assert cost_lines(tmp_path / "nothing", runs) == []


def test_the_report_regenerates_from_the_committed_files_alone_and_says_what_the_profile_lacks(tmp_path, monkeypatch):
    """Two cells (n = 2 single and multi, 2 seeds), thinned, then only what git keeps of them copied: config.json,
    metrics.json and the lean logs; the copy's report equals the original's, and against a profile of three seeds
    the completeness table names the missing seed and what the complete runs recorded."""
    import shutil
    import subprocess

    from sb3_multicritic.experiments.grid import PROFILES
    from sb3_multicritic.experiments.report import thin_logs

    root = tmp_path / "runs"
    run_grid(tiny_grid(), root, workers=2)
    thin_logs(root)
    committed = tmp_path / "clone"
    kept = [
        path for path in root.rglob("*") if path.is_file() and path.name in ("config.json", "metrics.json", "progress.csv.gz")
    ]
    assert len(kept) == 12  # 4 runs x (config, metrics, one attempt's log)
    ignored = subprocess.run(  # what the repository's .gitignore keeps of a run folder under docs/results
        [
            "git",
            "check-ignore",
            "--no-index",
            *(f"docs/results/x/runs/{p.relative_to(root)}" for p in root.rglob("*") if p.is_file()),
        ],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parents[1],
    ).stdout.split()
    assert {Path(name).name for name in ignored} >= {"model.zip", "run.lock"} and not any(
        Path(name).name in ("config.json", "metrics.json", "progress.csv.gz") for name in ignored
    )
    for path in kept:
        (committed / path.relative_to(root)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, committed / path.relative_to(root))
    profile = dict(env_id="quad_envs/MultiQuadNav-v0", critics=["single", "multi"], n_drones=[2], seeds=3, timesteps=512)
    monkeypatch.setitem(PROFILES, "two-cells", profile)
    before = write_report(root, tmp_path / "before", profile="two-cells").read_text()
    after = write_report(committed, tmp_path / "after", profile="two-cells").read_text()
    assert after == before
    assert "4 of 6 runs complete at 512 steps (seeds 0-2 per cell)" in after
    for critic in ("single", "multi"):
        assert f"| 2 | {critic} | 2 of 3 | 2 | float32 (2) | False (2) |" in after


def test_the_setup_lists_a_machine_once_however_its_records_differ_in_what_it_leaves_out():
    from sb3_multicritic.experiments.report import setup_lines

    machine = dict(platform="Linux", cpu_model="AMD EPYC", cpus=2, python="3.11", torch="2.13", native_bfloat16=True)
    machine.update(stable_baselines3="2.9", gymnasium="1.4")
    runs = [
        dict(timesteps=100, seed=seed, eval_episodes=2, hyperparams={}, critic="multi", wall_seconds=60.0, machine=m)
        for seed, m in enumerate([dict(machine, cpu_flags="a"), dict(machine, cpu_flags="b"), dict(machine, cpus=4)])
    ]
    lines = setup_lines(runs)
    machines = [line for line in lines if line.startswith("- Machine")]
    assert len(machines) == 2 and machines[0].startswith("- Machine (2 runs): Linux, AMD EPYC, 2 CPUs")
    assert "- Machine (1 run): Linux, AMD EPYC, 4 CPUs" in machines[1]
    assert any("last attempt: 0.05 h in all (median 60 s per run" in line for line in lines)


def test_a_budget_per_number_of_drones_reaches_each_run_and_must_name_every_fleet():
    from sb3_multicritic.experiments.grid import describe_budget

    specs = grid("quad_envs/MultiQuadNav-v0", [2, 3], ["multi"], 1, {2: 256, 3: 512}, hyperparams=HYPERPARAMS)
    assert {spec.n_drones: spec.timesteps for spec in specs} == {2: 256, 3: 512}
    assert describe_budget({3: 512, 2: 256}) == "256 at n = 2, 512 at n = 3" and describe_budget(6_000_000) == "6,000,000"
    with pytest.raises(ValueError, match=r"none for n = \[3\]"):
        grid("quad_envs/MultiQuadNav-v0", [2, 3], ["multi"], 1, {2: 256}, hyperparams=HYPERPARAMS)
