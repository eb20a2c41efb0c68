"""
Equal tuning: the same Optuna study for every critic, through the zoo launcher's ``optimize`` (rl_zoo3).

Every arm gets one search space (:func:`sample_params`: the learning rate, epochs, clip range, entropy coefficient,
GAE lambda, minibatch size and value normalization; the entry's architecture, ``policy_kwargs`` and env settings
kept), the same number of trials of the same budget, the same pruner and the same sampler seed, and every trial is
scored the same way: the mean summed reward of ``eval_episodes`` deterministic episodes on the Bullet env with the
task's evaluation settings (the launcher's evaluation envs, seeded alike in every trial). The studies live in one
Optuna journal file (one study per arm, ``fair_<critic>``), meant to be committed as trials finish. Optuna's journal
has no heartbeat, so a trial whose process was killed would stay RUNNING for ever and count as run:
:func:`prepare_study` marks such trials failed and enqueues their parameters, so that a resumed study runs exactly
the missing trials (one machine at a time on a journal).

The sampler's random start is seeded per process, so every process that continues a study would draw the same first
parameters again. The startup trials' parameters are therefore drawn once, from the seed alone
(:func:`startup_parameters`, what an uninterrupted study's TPE start draws), and enqueued where the study lacks them:
every arm runs the same ``n_startup_trials`` configurations, whichever process runs them. A configuration run twice
(a study continued before this rule) counts once toward the trials and its values are averaged
(:func:`distinct_trials`); the repeats measure the trial's noise.
"""

from pathlib import Path
from typing import Any

#: The study's defaults: the fair comparison's protocol (issue: every arm tuned alike, at n = 7).
TUNING = dict(
    env_id="quad_envs/MultiQuadNav-v0",
    n_drones=7,
    config="mcppo_from_scratch",
    trials=24,
    timesteps=2_000_000,
    eval_episodes=20,
    n_evaluations=4,
    n_startup_trials=8,
    seed=0,
    storage="docs/results/fair/tuning/studies.log",
)
#: The search space: name -> the values (categorical) or the (low, high) of a log-uniform range.
SEARCH_SPACE: dict[str, Any] = dict(
    learning_rate=(5e-5, 1e-3),
    n_epochs=[5, 10, 20],
    clip_range=[0.1, 0.2, 0.3],
    ent_coef=(1e-8, 1e-2),
    gae_lambda=[0.9, 0.95, 0.98],
    batch_size=[512, 1024, 2048, 4096],
    normalize_value=[False, True],
)


def sample_params(trial: Any, n_actions: int = 0, n_envs: int = 0, additional_args: dict | None = None) -> dict[str, Any]:
    """
    The project's sampler for ``mcppo`` (rl_zoo3's signature): :data:`SEARCH_SPACE`, nothing else, so that the
    entry's ``net_arch``, ``policy_kwargs`` (``shared_actor``), ``n_steps``, ``gamma`` and env settings stay as they
    are (rl_zoo3's PPO sampler samples the architecture and replaces ``policy_kwargs``).
    """
    params: dict[str, Any] = {}
    for name, values in SEARCH_SPACE.items():
        if isinstance(values, tuple):
            params[name] = trial.suggest_float(name, *values, log=True)
        else:
            params[name] = trial.suggest_categorical(name, values)
    return params


def convert_params(params: dict[str, Any]) -> dict[str, Any]:
    """A trial's parameters as the algorithm's arguments (rl_zoo3's converter; :func:`sample_params` samples them as
    they are)."""
    return dict(params)


def study_name(critic: str) -> str:
    """The study of one arm in the shared journal."""
    return f"fair_{critic}"


def journal(storage: str | Path) -> Any:
    """The Optuna journal storage of ``storage`` (a ``.log`` file)."""
    import optuna

    Path(storage).parent.mkdir(parents=True, exist_ok=True)
    return optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage)))


def startup_parameters(n_startup_trials: int = TUNING["n_startup_trials"], seed: int = TUNING["seed"]) -> list[dict]:
    """
    The parameters of a study's first ``n_startup_trials`` trials: Optuna's ``RandomSampler(seed)`` over
    :data:`SEARCH_SPACE`, the draws the TPE sampler's random start makes in a process that runs the study from its
    first trial.
    """
    import optuna

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed))
    draws = []
    for _ in range(n_startup_trials):
        trial = study.ask()
        draws.append(sample_params(trial))
        study.tell(trial, 0.0)
    return draws


def prepare_study(
    storage: str | Path,
    name: str,
    n_startup_trials: int = TUNING["n_startup_trials"],
    seed: int = TUNING["seed"],
) -> dict[str, int]:
    """
    Before a study goes on: its RUNNING trials (left by a killed process; run one study process per machine) marked
    failed and their parameters enqueued to be run again (unless a trial has them already), then each of the
    :func:`startup_parameters` that no trial of the study has (waiting, complete or pruned) enqueued, in order (the
    study created, maximizing, if it does not exist).

    :return: the number of trials per state after the change, ``requeued`` (stale trials) and ``enqueued`` (startup
        configurations added)
    """
    import optuna
    from optuna.trial import TrialState

    store = journal(storage)
    study = optuna.create_study(storage=store, study_name=name, direction="maximize", load_if_exists=True)
    kept = (TrialState.WAITING, TrialState.COMPLETE, TrialState.PRUNED)
    have = [_parameters(trial) for trial in study.get_trials(deepcopy=False, states=kept)]
    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    for trial in stale:
        store.set_trial_state_values(trial._trial_id, state=TrialState.FAIL)
        if trial.params and trial.params not in have:
            study.enqueue_trial(trial.params, user_attrs={"requeued_from": trial.number})
            have.append(dict(trial.params))
    enqueued = 0
    for index, params in enumerate(startup_parameters(n_startup_trials, seed)):
        if params not in have:
            study.enqueue_trial(params, user_attrs={"startup": index})
            enqueued += 1
    counts: dict[str, int] = {"requeued": len(stale), "enqueued": enqueued}
    for trial in study.get_trials(deepcopy=False):
        counts[trial.state.name] = counts.get(trial.state.name, 0) + 1
    return counts


def _parameters(trial: Any) -> dict[str, Any]:
    """A trial's parameters: sampled (``params``) or, while it waits, enqueued (``system_attrs["fixed_params"]``)."""
    return dict(trial.params or trial.system_attrs.get("fixed_params", {}))


def repeated_trials(storage: str | Path, name: str) -> int:
    """How many of the study's complete or pruned trials repeat the configuration of an earlier one."""
    import optuna
    from optuna.trial import TrialState

    try:
        study = optuna.load_study(study_name=name, storage=journal(storage))
    except KeyError:
        return 0
    finished = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED))
    return len(finished) - len({repr(sorted(trial.params.items())) for trial in finished})


def optimize_arguments(
    critic: str,
    storage: str | Path = TUNING["storage"],
    env_id: str = TUNING["env_id"],
    n_drones: int | None = TUNING["n_drones"],
    config: str | Path = TUNING["config"],
    trials: int = TUNING["trials"],
    timesteps: int = TUNING["timesteps"],
    eval_episodes: int = TUNING["eval_episodes"],
    n_evaluations: int = TUNING["n_evaluations"],
    n_startup_trials: int = TUNING["n_startup_trials"],
    seed: int = TUNING["seed"],
    log_folder: str | Path = "runs/tuning",
) -> list[str]:
    """The zoo launcher's ``optimize`` arguments of one arm's study (see the module's docstring; ``n_drones`` None:
    the entry's env arguments as they are, for an env without fleets)."""
    from sb3_multicritic.zoo.entry import shipped_config

    return [
        "optimize",
        "--algo",
        "mcppo",
        "--env",
        env_id,
        "--conf-file",
        str(shipped_config(str(config))),
        "-params",
        f"critic:'{critic}'",  # rl_zoo3 evaluates the values as Python
        *(["--env-kwargs", f"n_drones:{n_drones}"] if n_drones is not None else []),
        "-n",
        str(timesteps),
        "--n-trials",
        str(trials),
        "--max-total-trials",
        str(trials),
        "--n-jobs",
        "1",
        "--sampler",
        "tpe",
        "--pruner",
        "median",
        "--n-startup-trials",
        str(n_startup_trials),
        "--n-evaluations",
        str(n_evaluations),
        "--eval-episodes",
        str(eval_episodes),
        "--seed",
        str(seed),
        "--storage",
        str(storage),
        "--study-name",
        study_name(critic),
        "--num-threads",
        "1",
        "--no-optim-plots",
        "-f",
        str(log_folder),
    ]


def tune(critic: str, **settings: Any) -> dict[str, int]:
    """
    Run (or continue) one arm's study to its number of distinct configurations: stale trials re-queued and the
    startup configurations enqueued (:func:`prepare_study`), then the zoo launcher's ``optimize`` (which needs the
    ``[zoo]`` extra), its trial count raised by the study's repeated configurations (:func:`repeated_trials`).

    :param settings: :func:`optimize_arguments`' keywords
    :return: the number of trials per state when it ends
    """
    from sb3_multicritic.zoo.__main__ import main

    storage = settings.get("storage", TUNING["storage"])
    startup = dict(
        n_startup_trials=settings.get("n_startup_trials", TUNING["n_startup_trials"]),
        seed=settings.get("seed", TUNING["seed"]),
    )
    prepare_study(storage, study_name(critic), **startup)
    trials = settings.pop("trials", TUNING["trials"]) + repeated_trials(storage, study_name(critic))
    main(optimize_arguments(critic, trials=trials, **settings))
    return prepare_study(storage, study_name(critic), **startup)


#: The choice after the study: each arm's best ``top`` trials re-run on ``seeds`` fresh seeds from ``first_seed``.
PICK = dict(top=3, seeds=3, first_seed=100)


def finished_trials(storage: str | Path, name: str) -> list[Any]:
    """The study's complete trials, best first."""
    import optuna
    from optuna.trial import TrialState

    study = optuna.load_study(study_name=name, storage=journal(storage))
    return sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda trial: -trial.value)


def distinct_trials(storage: str | Path, name: str) -> list[dict[str, Any]]:
    """
    The study's complete trials by configuration, best first: for each distinct parameter set its first trial's
    ``number``, its ``params``, the ``values`` of every complete trial that ran it and their mean, ``value``.
    """
    groups: dict[str, dict[str, Any]] = {}
    for trial in sorted(finished_trials(storage, name), key=lambda trial: trial.number):
        key = repr(sorted(trial.params.items()))
        group = groups.setdefault(key, dict(number=trial.number, params=trial.params, values=[]))
        group["values"].append(trial.value)
    for group in groups.values():
        group["value"] = sum(group["values"]) / len(group["values"])
    return sorted(groups.values(), key=lambda group: -group["value"])


def pick(
    critic: str,
    root: str | Path,
    entry_file: str | Path,
    storage: str | Path = TUNING["storage"],
    env_id: str = TUNING["env_id"],
    n_drones: int = TUNING["n_drones"],
    config: str | Path = TUNING["config"],
    trials: int = TUNING["trials"],
    timesteps: int = TUNING["timesteps"],
    eval_episodes: int = TUNING["eval_episodes"],
    top: int = PICK["top"],
    seeds: int = PICK["seeds"],
    first_seed: int = PICK["first_seed"],
    workers: int | None = None,
) -> dict[str, Any]:
    """
    Choose an arm's recipe: its study's best ``top`` trials (the study must have its ``trials`` complete) re-run on
    ``seeds`` fresh seeds with the trial's budget (grid runs under ``root/trial_<number>``, resumable, scored as the
    trials were: ``eval_episodes`` deterministic Bullet episodes of the evaluation settings), the one with the best
    mean written as the arm's entry file (the base entry with the trial's parameters and ``critic``), and
    ``root/summary.json`` (every trial's value, the re-runs, the choice).

    :raises ValueError: when the study has fewer complete trials than ``trials``
    """
    import json

    import yaml

    from sb3_multicritic.common.checkpoints import write_json_atomically
    from sb3_multicritic.experiments.grid import grid, run_grid
    from sb3_multicritic.experiments.report import collect
    from sb3_multicritic.zoo.entry import read_entry

    name = study_name(critic)
    done = distinct_trials(storage, name)
    if len(done) < trials:
        raise ValueError(f"study {name} in {storage} has {len(done)} of its {trials} trials complete: run tune first")
    root = Path(root)
    reruns = []
    for trial in done[:top]:
        folder = root / f"trial_{trial['number']}"
        specs = grid(
            env_id,
            [n_drones],
            [critic],
            seeds,
            timesteps,
            eval_episodes=eval_episodes,
            config=config,
            overrides=convert_params(trial["params"]),
            first_seed=first_seed,
        )
        run_grid(specs, folder, workers=workers)
        values = [run["aggregated_reward"] for run in collect(folder)]
        reruns.append(
            dict(
                trial=trial["number"],
                value=trial["value"],
                params=trial["params"],
                rerun_values=values,
                rerun_mean=sum(values) / len(values),
            )
        )
    best = max(reruns, key=lambda rerun: rerun["rerun_mean"])
    path, _ = read_entry(env_id, config)
    raw = (yaml.safe_load(Path(path).read_text()) or {})[env_id]
    chosen = {**raw, **convert_params(best["params"]), "critic": critic}
    header = (
        f"# The {critic} arm's tuned entry: {name}'s trial {best['trial']} of {len(done)} (study value {best['value']:.4g}),"
        f"\n# chosen on the mean of {seeds} fresh seeds ({best['rerun_mean']:.4g}) among the best {top} trials; base entry"
        f" {Path(path).name}.\n# Written by python -m sb3_multicritic.experiments tune-pick --critic {critic}.\n"
    )
    Path(entry_file).write_text(header + yaml.safe_dump({env_id: chosen}, sort_keys=False))
    summary = dict(
        critic=critic,
        study=name,
        storage=str(storage),
        trials=done,
        reruns=reruns,
        chosen=best["trial"],
        entry_file=str(entry_file),
    )
    write_json_atomically(root / "summary.json", json.loads(json.dumps(summary, default=str)))
    return summary


def _configuration_line(group: dict[str, Any]) -> str:
    values = f" (mean of {', '.join(f'{value:.4g}' for value in group['values'])})" if len(group["values"]) > 1 else ""
    return f"- trial {group['number']}: {group['value']:.4g}{values} ({_format_params(group['params'])})"


def _format_params(params: dict[str, Any]) -> str:
    return ", ".join(f"{key} {value:.3g}" if isinstance(value, float) else f"{key} {value}" for key, value in params.items())


def study_report(
    storage: str | Path = TUNING["storage"],
    reruns: str | Path = "docs/results/fair/tuning/reruns",
    critics: tuple[str, ...] = ("single", "hybrid", "multi", "shared"),
    trials: int = TUNING["trials"],
    best: int = 5,
) -> str:
    """
    The studies' summary as markdown: per arm its trials (distinct complete configurations of ``trials``, the
    repeats among the complete trials, pruned, failed, running), the ``best`` best configurations with their
    parameters (a repeated one by the mean of its values, each listed), how flat the optimum is (the configurations'
    values: best, median, how many within a tenth of their range of the best), and, once ``tune-pick`` ran, the
    re-runs of the best trials on fresh seeds and the chosen one (``reruns/<critic>/summary.json``).
    """
    import json

    import numpy as np
    import optuna
    from optuna.trial import TrialState

    storage_object = journal(storage)
    names = {summary.study_name for summary in optuna.get_all_study_summaries(storage_object)}
    lines = [
        "# The fair comparison's tuning: one study per arm",
        "",
        f"Each arm's Optuna study (`{storage}`; the protocol in `sb3_multicritic/experiments/tuning.py`: n = "
        f"{TUNING['n_drones']}, {trials} trials of {TUNING['timesteps']:,} steps, the same search space, sampler seed "
        f"and pruner; every trial scored by {TUNING['eval_episodes']} deterministic Bullet episodes of the task's "
        "evaluation settings). Written by `python -m sb3_multicritic.experiments tune-report`.",
        "",
        "How flat the optimum is: the configurations within a tenth of their range (best - worst) of the best. A",
        "configuration run twice (a study continued before the startup configurations were drawn from the seed alone)",
        "counts once, by the mean of its values; its repeats measure a trial's noise.",
        "",
        "| arm | complete | repeats | pruned | failed | running | best | median | within a tenth of the range of the best |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    details = []
    for critic in critics:
        name = study_name(critic)
        if name not in names:
            lines.append(f"| {critic} | 0 of {trials} | 0 | 0 | 0 | 0 | n/a | n/a | n/a |")
            continue
        study = optuna.load_study(study_name=name, storage=storage_object)
        states = [trial.state for trial in study.trials]
        done = distinct_trials(storage, name)
        repeats = sum(len(group["values"]) - 1 for group in done)
        values = np.array([group["value"] for group in done])
        if len(values):
            top, median = values[0], float(np.median(values))
            near = int(np.sum(values >= top - 0.1 * (top - values[-1])))
            numbers = f"{top:.4g} | {median:.4g} | {near} of {len(values)}"
        else:
            numbers = "n/a | n/a | n/a"
        counts = [states.count(state) for state in (TrialState.PRUNED, TrialState.FAIL, TrialState.RUNNING)]
        lines.append(
            f"| {critic} | {len(done)} of {trials} | {repeats} | {counts[0]} | {counts[1]} | {counts[2]} | {numbers} |"
        )
        details += [f"## {critic}: the best {min(best, len(done))} configurations", ""]
        details += [_configuration_line(group) for group in done[:best]] or ["- none yet"]
        summary_path = Path(reruns) / critic / "summary.json"
        if summary_path.exists():
            summary = json.loads(summary_path.read_text())
            details += ["", f"Re-runs on fresh seeds (`{summary_path}`):", ""]
            for rerun in summary["reruns"]:
                seeds = ", ".join(f"{value:.4g}" for value in rerun["rerun_values"])
                chosen = " **chosen**" if rerun["trial"] == summary["chosen"] else ""
                details.append(
                    f"- trial {rerun['trial']} (study {rerun['value']:.4g}): {seeds}; mean {rerun['rerun_mean']:.4g}{chosen}"
                )
            details.append(f"\nEntry file: `{summary['entry_file']}`.")
        details.append("")
    return "\n".join([*lines, "", *details]).rstrip() + "\n"


__all__ = [
    "PICK",
    "SEARCH_SPACE",
    "TUNING",
    "convert_params",
    "distinct_trials",
    "finished_trials",
    "optimize_arguments",
    "pick",
    "prepare_study",
    "repeated_trials",
    "sample_params",
    "startup_parameters",
    "study_report",
    "tune",
]
