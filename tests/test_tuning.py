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


def test_a_study_killed_mid_trial_resumes_from_its_storage_and_runs_only_the_missing_trials(tmp_path):
    config, storage = tmp_path / "toy.yml", tmp_path / "studies.log"
    config.write_text(ENTRY)
    settings = dict(
        storage=str(storage),
        env_id="sb3_multicritic/MultiAgentGoal-v0",
        n_drones=None,
        config=str(config),
        trials=4,
        timesteps=4096,
        eval_episodes=2,
        n_evaluations=2,
        n_startup_trials=1,
        log_folder=str(tmp_path / "logs"),
    )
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


def test_every_arm_gets_the_same_study_settings():
    arguments = {critic: optimize_arguments(critic) for critic in ("single", "hybrid", "multi", "shared")}
    for critic, args in arguments.items():
        assert args[args.index("--study-name") + 1] == f"fair_{critic}"
        assert args[args.index("-params") + 1] == f"critic:'{critic}'"
    stripped = [[a for a in args if a not in (f"fair_{critic}", f"critic:'{critic}'")] for critic, args in arguments.items()]
    assert all(args == stripped[0] for args in stripped)
    assert "--max-total-trials" in stripped[0] and "tpe" in stripped[0] and "median" in stripped[0]
