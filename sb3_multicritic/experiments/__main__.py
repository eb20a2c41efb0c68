"""``python -m sb3_multicritic.experiments run|report``: the paper's critic-comparison grid and its report.

python -m sb3_multicritic.experiments run --profile quick --root results/quick
python -m sb3_multicritic.experiments run --profile local --root results/local --workers 2
python -m sb3_multicritic.experiments run --profile quick --root results/warm --conf-file zoo_configs/mcppo.yml
python -m sb3_multicritic.experiments run --profile local --root results/joint --critics multi --hyperparams ratio:joint
python -m sb3_multicritic.experiments run --profile quick --root results/wind --env-kwargs wind:gusts
python -m sb3_multicritic.experiments run --profile paper --root results/paper --backend ray --ray-address auto
python -m sb3_multicritic.experiments report --root results/quick --out docs/results
python -m sb3_multicritic.experiments report --root docs/results/fair/runs --out docs/results/fair --profile fair
python -m sb3_multicritic.experiments thin --root results/quick
python -m sb3_multicritic.experiments tune --critic multi   (the fair comparison's study of one arm; needs [zoo])
python -m sb3_multicritic.experiments tune-pick --critic multi   (its best trials on fresh seeds: zoo_configs/fair_multi.yml)
python -m sb3_multicritic.experiments tune-report   (the studies' summary: docs/results/fair/tuning/README.md)
"""

import argparse
from collections import Counter
from pathlib import Path

from rich.console import Console
from rich.table import Table

from sb3_multicritic.common.type_aliases import CRITIC_MODES
from sb3_multicritic.experiments.grid import PROFILES, describe_budget, grid, run_grid
from sb3_multicritic.experiments.report import thin_logs, write_report
from sb3_multicritic.experiments.tuning import PICK, TUNING, pick, study_name, study_report
from sb3_multicritic.experiments.tuning import tune as tune_study
from sb3_multicritic.tools.cli import add_debug_flag, parse_key_values, run_command


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m sb3_multicritic.experiments", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run the grid (complete runs are skipped, interrupted ones resume)")
    run.add_argument("--profile", choices=sorted(PROFILES), default="quick")
    run.add_argument("--root", type=Path, required=True, help="results folder, one subfolder per run")
    run.add_argument("--env-id")
    run.add_argument("--n-drones", type=int, nargs="+")
    run.add_argument("--critics", nargs="+", choices=CRITIC_MODES)
    run.add_argument("--seeds", type=int)
    run.add_argument("--timesteps", type=int, help="budget per run in env steps")
    run.add_argument("--from-scratch", action="store_true", help="without the entry's callbacks (its warm start)")
    run.add_argument(
        "-conf",
        "--conf-file",
        nargs="+",
        metavar="FILE | CRITIC=FILE",
        help="hyperparameter file of the runs (default: the profile's, the shipped zoo_configs/mcppo_from_scratch.yml), "
        "or one per critic (e.g. single=zoo_configs/fair_single.yml multi=zoo_configs/fair_multi.yml)",
    )
    run.add_argument(
        "-params",
        "--hyperparams",
        nargs="+",
        default=[],
        metavar="KEY:VALUE",
        help="override keys of the hyperparameter file's entry, values read as YAML (e.g. ratio:per_dim n_epochs:5)",
    )
    run.add_argument(
        "--env-kwargs",
        nargs="+",
        default=[],
        metavar="KEY:VALUE",
        help="env arguments merged into the entry's env_kwargs (a key given here wins), values read as YAML",
    )
    run.add_argument("--backend", choices=["local", "ray"], default="local")
    run.add_argument("--workers", type=int, help="parallel runs (default: the number of cores)")
    run.add_argument("--ray-address", help="an existing Ray cluster (default: a local instance)")
    run.add_argument(
        "--num-threads",
        type=int,
        default=1,
        help="torch threads per run (default 1, fastest for runs side by side; 2 lets a lone long run use two cores)",
    )
    report = commands.add_parser("report", help="tables and figures from a results folder")
    report.add_argument("--root", type=Path, required=True)
    report.add_argument("--out", type=Path, required=True)
    report.add_argument("--title", default=None, help="what the runs are (e.g. the profile), in the report's heading")
    report.add_argument(
        "--pool-precisions", action="store_true", help="pool runs of different precision in one cell (said in the header)"
    )
    report.add_argument(
        "--profile", choices=sorted(PROFILES), help="the grid profile of the runs: the report opens with its completeness"
    )
    tune = commands.add_parser("tune", help="run or continue one arm's Optuna study (the fair comparison's tuning)")
    tune.add_argument("--critic", choices=CRITIC_MODES, required=True)
    for key, value in TUNING.items():
        tune.add_argument(f"--{key.replace('_', '-')}", type=type(value), default=value, help=f"default: {value}")
    choose = commands.add_parser(
        "tune-pick", help="re-run an arm's best trials on fresh seeds and write its entry (after tune)"
    )
    choose.add_argument("--critic", choices=CRITIC_MODES, required=True)
    choose.add_argument("--root", type=Path, default=Path("docs/results/fair/tuning/reruns"), help="grid runs of the re-runs")
    choose.add_argument("--entry-file", type=Path, default=None, help="default: zoo_configs/fair_<critic>.yml")
    for key, value in {**TUNING, **PICK}.items():
        if key not in ("n_evaluations", "n_startup_trials", "seed"):
            choose.add_argument(f"--{key.replace('_', '-')}", type=type(value), default=value, help=f"default: {value}")
    choose.add_argument("--workers", type=int, default=None)
    summary = commands.add_parser("tune-report", help="the studies' summary as markdown (trials, best, flatness, re-runs)")
    summary.add_argument("--storage", type=Path, default=Path(TUNING["storage"]))
    summary.add_argument("--reruns", type=Path, default=Path("docs/results/fair/tuning/reruns"))
    summary.add_argument("--out", type=Path, default=Path("docs/results/fair/tuning/README.md"))
    thin = commands.add_parser("thin", help="lean logs of the complete runs, for committing (progress.csv -> .csv.gz)")
    thin.add_argument("--root", type=Path, required=True)
    thin.add_argument("--train-every", type=int, default=10, help="keep the train/* columns in every k-th row")
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    if args.command == "run":
        for flag, values in (
            ("--seeds", [args.seeds]),
            ("--timesteps", [args.timesteps]),
            ("--workers", [args.workers]),
            ("--num-threads", [args.num_threads]),
            ("--n-drones", args.n_drones or []),
        ):
            bad = [value for value in values if value is not None and value < 1]
            if bad:
                parser.error(f"{flag} must be positive integers, got {bad[0]}")
    console = Console()

    if args.command == "report":
        console.print(f"wrote {write_report(args.root, args.out, args.title, args.pool_precisions, args.profile)}")
        return
    if args.command == "tune":
        settings = {key: getattr(args, key) for key in TUNING}
        for key in ("n_drones", "trials", "timesteps", "eval_episodes", "n_evaluations"):
            if settings[key] < 1:
                parser.error(f"--{key.replace('_', '-')} must be a positive integer, got {settings[key]}")
        counts = tune_study(args.critic, **settings)
        console.print(f"study {study_name(args.critic)} in {args.storage}: {counts}")
        return
    if args.command == "tune-pick":
        keys = [key for key in {**TUNING, **PICK} if key not in ("n_evaluations", "n_startup_trials", "seed")]
        settings = {key: getattr(args, key) for key in keys}
        entry_file = args.entry_file or Path("zoo_configs") / f"fair_{args.critic}.yml"
        summary = pick(args.critic, args.root / args.critic, entry_file, workers=args.workers, **settings)
        console.print(f"{args.critic}: trial {summary['chosen']} chosen, written to {entry_file}")
        return
    if args.command == "tune-report":
        if not args.storage.is_file():
            raise FileNotFoundError(f"No study journal at {args.storage}: run tune first")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(study_report(args.storage, args.reruns, trials=TUNING["trials"]))
        console.print(f"wrote {args.out}")
        return
    if args.command == "thin":
        if args.train_every < 1:
            parser.error(f"--train-every must be a positive integer, got {args.train_every}")
        thinned = thin_logs(args.root, args.train_every)
        console.print(f"thinned {len(thinned)} logs of complete runs below {args.root}")
        return
    settings = dict(PROFILES[args.profile])
    profile_overrides = settings.pop("overrides", {})
    overrides = [key for key in ("env_id", "n_drones", "critics", "seeds", "timesteps") if getattr(args, key) is not None]
    for key in overrides:
        settings[key] = getattr(args, key)
    if args.conf_file is not None:
        settings["config"] = conf_files(args.conf_file, parser.error)
    hyperparams = {**profile_overrides, **parse_key_values(args.hyperparams, "--hyperparams")}
    env_kwargs = parse_key_values(args.env_kwargs, "--env-kwargs")
    if env_kwargs:
        hyperparams["env_kwargs"] = {**(hyperparams.get("env_kwargs") or {}), **env_kwargs}
    specs = grid(**settings, from_scratch=args.from_scratch, overrides=hyperparams)
    overrides += [f"{key}={value!r}" for key, value in hyperparams.items()]
    origin = f"{args.profile} profile" + (f", overriding {', '.join(overrides)}" if overrides else "")
    budget = describe_budget(settings["timesteps"])
    console.print(f"{len(specs)} runs of {budget} steps ({origin}) in {args.root}, {args.backend} backend")
    try:
        results = run_grid(
            specs,
            args.root,
            backend=args.backend,
            workers=args.workers,
            ray_address=args.ray_address,
            num_threads=args.num_threads,
        )
    except KeyboardInterrupt:
        console.print(
            f"interrupted: complete runs are kept in {args.root}; the same command again resumes the others "
            "from their last checkpoints"
        )
        raise SystemExit(130) from None
    table = Table(title="grid")
    for column in ("run", "status"):
        table.add_column(column)
    for result in results:
        table.add_row(
            result["name"], result["status"] + (f": {result['error'].splitlines()[-1]}" if "error" in result else "")
        )
    console.print(table)
    console.print(dict(Counter(result["status"] for result in results)))
    if any(result["status"] in ("failed", "busy") for result in results):
        raise SystemExit(1)


def conf_files(values: list[str], error) -> str | dict[str, str]:
    """``--conf-file``: one file, or ``critic=file`` pairs (one per critic)."""
    if len(values) == 1 and "=" not in values[0]:
        return values[0]
    pairs = dict(value.split("=", 1) for value in values if "=" in value)
    if len(pairs) != len(values) or not set(pairs) <= set(CRITIC_MODES):
        error(f"--conf-file takes one file or CRITIC=FILE pairs with critics among {CRITIC_MODES}, got {values}")
    return pairs


if __name__ == "__main__":
    run_command(main)
