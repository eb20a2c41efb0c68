"""Equal tuning: the project's search space only, and a study killed mid-trial that resumes from its storage and runs
only the missing trials."""

import os
import signal
import subprocess
import sys
import time

import optuna
import pytest
from optuna.trial import TrialState

from sb3_multicritic.experiments.tuning import SEARCH_SPACE, journal, optimize_arguments, sample_params, study_name

ENTRY = (
    "sb3_multicritic/MultiAgentGoal-v0:\n  n_envs: 2\n  n_timesteps: 4096\n  policy: MlpPolicy\n  n_steps: 64\n"
    '  policy_kwargs: "dict(net_arch=[16])"\n'
)


def test_the_sampler_draws_the_search_space_and_keeps_the_entry_s_architecture():
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(20):
        params = sample_params(study.ask())
        assert set(params) == set(SEARCH_SPACE)  # no net_arch, activation, n_steps or gamma: the entry's stay
        low, high = SEARCH_SPACE["learning_rate"]
        assert low <= params["learning_rate"] <= high and params["batch_size"] in SEARCH_SPACE["batch_size"]


def _counts(storage, name):
    study = optuna.load_study(study_name=name, storage=journal(storage))
    trials = study.get_trials(deepcopy=False)
    return {state: [t for t in trials if t.state == state] for state in TrialState}


def _toy_study(tmp_path, **settings):
    """A study's settings on the toy env (its entry written to ``tmp_path``), with ``settings`` replacing them."""
    config, storage = tmp_path / "toy.yml", tmp_path / "studies.log"
    config.write_text(ENTRY)
    defaults = dict(env_id="sb3_multicritic/MultiAgentGoal-v0", n_drones=None, eval_episodes=2, n_evaluations=2)
    return dict(defaults, storage=str(storage), config=str(config), log_folder=str(tmp_path / "logs"), **settings), storage


def test_a_study_killed_mid_trial_resumes_from_its_storage_and_runs_only_the_missing_trials(tmp_path):
    settings, storage = _toy_study(tmp_path, trials=4, timesteps=4096, n_startup_trials=1)
    script = f"from sb3_multicritic.experiments.tuning import tune; tune('multi', **{settings!r})"
    name = study_name("multi")
    process = subprocess.Popen([sys.executable, "-c", script], cwd=tmp_path, start_new_session=True)
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline:  # kill it inside its second trial
            if storage.exists():
                try:
                    counts = _counts(storage, name)
                except KeyError:
                    counts = None
                running = counts[TrialState.RUNNING] if counts else []
                sampled = running and len(running[0].params) == len(SEARCH_SPACE)
                if sampled and counts[TrialState.COMPLETE]:  # in its second trial, training
                    break
            assert process.poll() is None, "the study finished before it could be killed"
            time.sleep(0.05)
        else:
            pytest.fail("the study never reached its second trial")
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    killed = _counts(storage, name)
    (stale,) = killed[TrialState.RUNNING]  # no heartbeat: it stays RUNNING
    done_before = {t.number for t in killed[TrialState.COMPLETE] + killed[TrialState.PRUNED]}

    from sb3_multicritic.experiments.tuning import tune

    counts = tune("multi", **settings)
    after = _counts(storage, name)
    finished = after[TrialState.COMPLETE] + after[TrialState.PRUNED]
    assert len(finished) == 4 and counts["requeued"] == 0 and not after[TrialState.RUNNING]
    assert [t.number for t in after[TrialState.FAIL]] == [stale.number]  # the killed trial, marked failed
    rerun = [t for t in finished if t.user_attrs.get("requeued_from") == stale.number]
    assert len(rerun) == 1 and stale.params.items() <= rerun[0].params.items()  # and run again with its parameters
    assert done_before <= {t.number for t in finished}  # the trials done before the kill were not run again
    assert len(after[TrialState.COMPLETE]) + len(after[TrialState.PRUNED]) + len(after[TrialState.FAIL]) == 5


def test_a_continued_study_runs_the_startup_configurations_of_an_uninterrupted_one(tmp_path):
    """The sampler's random start is seeded per process: without the enqueued startup configurations a second
    process would draw the first process's first configuration again."""
    from sb3_multicritic.experiments.tuning import startup_parameters, tune

    settings, storage = _toy_study(tmp_path, timesteps=1024, eval_episodes=1, n_evaluations=1, n_startup_trials=3, seed=5)
    tune("single", trials=1, **settings)  # one process, one trial
    counts = tune("single", trials=3, **settings)  # another process goes on
    study = optuna.load_study(study_name=study_name("single"), storage=journal(storage))
    assert counts["enqueued"] == 0 and counts.get("WAITING", 0) == 0
    assert [trial.params for trial in study.trials] == startup_parameters(3, seed=5)
    assert startup_parameters(3, seed=5) != startup_parameters(3, seed=6)


def test_a_repeated_configuration_counts_once_by_the_mean_of_its_values(tmp_path):
    from optuna.distributions import CategoricalDistribution

    from sb3_multicritic.experiments.tuning import distinct_trials, repeated_trials

    storage = tmp_path / "studies.log"
    study = optuna.create_study(storage=journal(storage), study_name="fair_multi", direction="maximize")
    distributions = {"n_epochs": CategoricalDistribution([5, 10, 20])}
    for epochs, value in ((5, 2.0), (20, 1139.0), (5, 6.0), (20, 1107.0), (10, 50.0)):
        study.add_trial(optuna.trial.create_trial(params={"n_epochs": epochs}, distributions=distributions, value=value))
    assert repeated_trials(storage, "fair_multi") == 2 and repeated_trials(storage, "fair_single") == 0
    groups = distinct_trials(storage, "fair_multi")
    assert [(group["number"], group["values"], group["value"]) for group in groups] == [
        (1, [1139.0, 1107.0], 1123.0),
        (4, [50.0], 50.0),
        (0, [2.0, 6.0], 4.0),
    ]


def test_every_arm_gets_the_same_study_settings():
    arguments = {critic: optimize_arguments(critic) for critic in ("single", "hybrid", "multi", "shared")}
    for critic, args in arguments.items():
        assert args[args.index("--study-name") + 1] == f"fair_{critic}"
        assert args[args.index("-params") + 1] == f"critic:'{critic}'"
    stripped = [[a for a in args if a not in (f"fair_{critic}", f"critic:'{critic}'")] for critic, args in arguments.items()]
    assert all(args == stripped[0] for args in stripped)
    assert "--max-total-trials" in stripped[0] and "tpe" in stripped[0] and "median" in stripped[0]


def test_the_pick_re_runs_the_best_trials_on_fresh_seeds_and_writes_the_arm_s_entry(tmp_path):
    import yaml

    from sb3_multicritic.experiments.tuning import finished_trials, pick, tune

    config, storage = tmp_path / "nav.yml", tmp_path / "studies.log"
    config.write_text(
        "quad_envs/MultiQuadNav-v0:\n  n_envs: 4\n  n_timesteps: 512\n  policy: MlpPolicy\n  n_steps: 64\n"
        "  vectorization_mode: vector_entry_point\n"
        '  policy_kwargs: "dict(shared_actor=True, net_arch=[16])"\n'
        "  env_kwargs:\n    observe_neighbors: 1\n    episode_seconds: 1.0\n"
    )
    study = dict(storage=str(storage), n_drones=2, config=str(config), trials=3, timesteps=512, eval_episodes=2)
    tune("shared", n_evaluations=1, n_startup_trials=1, log_folder=str(tmp_path / "logs"), **study)
    with pytest.raises(ValueError, match="has 3 of its 4 trials complete: run tune first"):
        pick("shared", tmp_path / "reruns", tmp_path / "fair_shared.yml", **{**study, "trials": 4})
    summary = pick("shared", tmp_path / "reruns", tmp_path / "fair_shared.yml", top=2, seeds=2, first_seed=100, **study)
    best_two = [trial.number for trial in finished_trials(storage, "fair_shared")[:2]]
    assert [rerun["trial"] for rerun in summary["reruns"]] == best_two
    for rerun in summary["reruns"]:
        assert len(rerun["rerun_values"]) == 2  # seeds 100 and 101, fresh
        (run_folder,) = (tmp_path / "reruns" / f"trial_{rerun['trial']}").glob("*/n2/shared")
        assert sorted(folder.name for folder in run_folder.iterdir()) == ["seed100", "seed101"]
    chosen = max(summary["reruns"], key=lambda rerun: rerun["rerun_mean"])
    assert summary["chosen"] == chosen["trial"]
    entry = yaml.safe_load((tmp_path / "fair_shared.yml").read_text())["quad_envs/MultiQuadNav-v0"]
    assert entry["critic"] == "shared" and entry["env_kwargs"] == {"observe_neighbors": 1, "episode_seconds": 1.0}
    assert {key: entry[key] for key in SEARCH_SPACE} == chosen["params"]  # the trial's parameters, the rest the base's
    assert entry["policy_kwargs"] == "dict(shared_actor=True, net_arch=[16])"
    from sb3_multicritic.zoo.entry import validate_config

    validate_config(tmp_path / "fair_shared.yml", "mcppo")  # the launcher and the grid take it as it is
    # the studies' summary page: the counts, the best trials, the re-runs and the choice
    from sb3_multicritic.experiments.tuning import study_report

    (tmp_path / "by_arm" / "shared").mkdir(parents=True)  # the command's layout: <reruns>/<critic>/summary.json
    (tmp_path / "reruns" / "summary.json").rename(tmp_path / "by_arm" / "shared" / "summary.json")
    page = study_report(storage, tmp_path / "by_arm", trials=3)
    values = sorted((trial.value for trial in finished_trials(storage, "fair_shared")), reverse=True)
    within = sum(value >= values[0] - 0.1 * (values[0] - values[-1]) for value in values)
    assert f"| shared | 3 of 3 | 0 | 0 | 0 | 0 | {values[0]:.4g} | {sorted(values)[1]:.4g} | {within} of 3 |" in page
    assert "| single | 0 of 3 | 0 | 0 | 0 | 0 | n/a | n/a | n/a |" in page
    assert f"mean {chosen['rerun_mean']:.4g} **chosen**" in page and "fair_shared.yml" in page
