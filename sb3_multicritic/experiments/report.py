"""The paper's tables and figures from a results folder written by :func:`~sb3_multicritic.experiments.grid.run_grid`."""

import csv
import json
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from sb3_multicritic.common.type_aliases import CRITIC_MODES

CRITIC_ORDER = CRITIC_MODES
#: The paper's multi / single ratios of the mean aggregated reward per number of drones (its Table I; negligible
#: at n = 2), shown beside ours for the navigation env.
PAPER_MULTI_OVER_SINGLE = {4: 1.22, 5: 1.19, 6: 1.29, 7: 1.06, 10: 1.15, 14: 1.11}


def collect(root: str | Path) -> list[dict[str, Any]]:
    """The ``metrics.json`` of every complete run below ``root``."""
    return [json.loads(path.read_text()) for path in sorted(Path(root).glob("**/metrics.json"))]


def incomplete(root: str | Path) -> list[tuple[str, str]]:
    """
    The runs below ``root`` that started (``config.json``) but have no ``metrics.json``: their folder, relative to
    ``root``, and why (the last line of ``error.txt``, else "not finished").
    """
    root = Path(root)
    missing = []
    for config in sorted(root.glob("**/config.json")):
        folder = config.parent
        if not (folder / "metrics.json").exists():
            error = folder / "error.txt"
            lines = error.read_text().strip().splitlines() if error.exists() else []
            missing.append((str(folder.relative_to(root)), f"failed: {lines[-1]}" if lines else "not finished"))
    return missing


def progress_rows(run_folder: str | Path) -> list[dict[str, float]]:
    """A run's logged rows over all its attempts, in step order (a resumed run has several)."""
    rows = []
    for path in sorted(Path(run_folder).glob("logs/attempt_*/progress.csv")):
        with path.open(newline="") as file:
            rows += [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in csv.DictReader(file)]
    return sorted(rows, key=lambda row: row.get("time/total_timesteps", 0.0))


def summarize(runs: list[dict[str, Any]]) -> dict[tuple[str, int, str], dict[str, Any]]:
    """Per (env, n, critic): mean, std, min, max of aggregated reward and similarity over seeds, and the rates."""
    cells: dict[tuple[str, int, str], list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        cells[(run["env_id"], run["n_drones"], run["critic"])].append(run)
    summary = {}
    for key, cell in cells.items():
        stats = {}
        for metric in ("aggregated_reward", "similarity"):
            values = np.array([run[metric] for run in cell])
            stats[metric] = dict(
                mean=float(values.mean()),
                std=float(values.std()),
                min=float(values.min()),
                max=float(values.max()),
                values=values.tolist(),
            )
        stats.update(
            seeds=len(cell),
            iterations=float(np.mean([run["iterations"] for run in cell])),
            success_rate=float(np.mean([run["success_rate"] for run in cell])),
            collision_rate=float(np.mean([run["collision_rate"] for run in cell])),
            at_target_rate=float(np.mean([run.get("at_target_rate", np.nan) for run in cell])),
        )
        summary[key] = stats
    return summary


def setup_lines(runs: list[dict[str, Any]]) -> list[str]:
    """What the runs were: budget, seeds, evaluation episodes, hyperparameters, wall time and machine."""
    budgets = sorted({run["timesteps"] for run in runs})
    seeds = sorted({run["seed"] for run in runs})
    lines = [
        "## Setup",
        "",
        f"- {len(runs)} runs; budget per run: {', '.join(f'{b:,}' for b in budgets)} env steps; "
        f"seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}); deterministic evaluation over "
        f"{', '.join(str(e) for e in sorted({run['eval_episodes'] for run in runs}))} episodes per run.",
    ]
    hyperparams = {json.dumps(run["hyperparams"], sort_keys=True) for run in runs}
    lines += [f"- Hyperparameters (the same for every critic): `{h}`." for h in sorted(hyperparams)]
    env_kwargs = {json.dumps(run.get("env_kwargs") or {}, sort_keys=True) for run in runs} - {"{}"}
    lines += [f"- Env arguments besides the number of drones: `{e}`." for e in sorted(env_kwargs)]
    walls = [run["wall_seconds"] for run in runs if "wall_seconds" in run]
    if walls:
        lines.append(
            f"- Wall time: {sum(walls) / 3600:.2f} h of runs in all (median {np.median(walls):.0f} s per run, one core each)."
        )
    machines = Counter(json.dumps(run["machine"], sort_keys=True) for run in runs if "machine" in run)
    for described, count in sorted(machines.items()):
        m = json.loads(described)
        lines.append(
            f"- Machine ({count} {'run' if count == 1 else 'runs'}): {m['platform']}, {m['cpus']} CPUs, Python {m['python']}, "
            f"torch {m['torch']}, Stable-Baselines3 {m['stable_baselines3']}, Gymnasium {m['gymnasium']}"
            + {True: ", native bfloat16", False: ", no native bfloat16 (mixed_precision hidden layers in float32)"}.get(
                m.get("native_bfloat16"), ""
            )
            + "."
        )
    return [*lines, ""]


def welch_p_value(a: list[float], b: list[float]) -> float:
    """Two-sided Welch t-test p-value of two samples (NaN when a sample has fewer than two values)."""
    from scipy import stats

    if len(a) < 2 or len(b) < 2:
        return float("nan")
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def markdown_tables(summary: dict[tuple[str, int, str], dict[str, Any]]) -> str:
    """Tables I and II of the paper (aggregated reward, similarity), the rates, and multi and hybrid vs single per n."""
    keys = sorted(summary, key=lambda key: (key[0], key[1], CRITIC_ORDER.index(key[2]) if key[2] in CRITIC_ORDER else 9))
    out = []
    for metric, title in (("aggregated_reward", "Aggregated reward"), ("similarity", "Similarity")):
        out += [
            f"### {title} (over seeds)",
            "",
            "| env | n | critic | seeds | mean | std | min | max | iterations |",
            "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
        ]
        for key in keys:
            s, m = summary[key], summary[key][metric]
            out.append(
                f"| {key[0]} | {key[1]} | {key[2]} | {s['seeds']} | {m['mean']:.4g} | {m['std']:.4g} | {m['min']:.4g} | "
                f"{m['max']:.4g} | {s['iterations']:.0f} |"
            )
        out.append("")
    out += [
        "### Success and collisions (deterministic evaluation, mean over seeds)",
        "",
        "| env | n | critic | success rate | collision rate | drones at target |",
        "| --- | ---: | --- | ---: | ---: | ---: |",
    ]
    out += [
        f"| {k[0]} | {k[1]} | {k[2]} | {summary[k]['success_rate']:.2f} | {summary[k]['collision_rate']:.2f} | "
        f"{summary[k]['at_target_rate']:.2f} |"
        for k in keys
    ]
    for arm in ("multi", "hybrid"):
        out += ["", *welch_table(summary, keys, arm)]
    return "\n".join(out) + "\n"


def welch_table(summary: dict[tuple[str, int, str], dict[str, Any]], keys: list[tuple[str, int, str]], arm: str) -> list[str]:
    """The rows of ``arm`` vs single per (env, n): means, difference, ratio and Welch p-value of the aggregated reward."""
    paper = arm == "multi"  # the paper reports multi against single
    out = [
        f"### {arm.capitalize()} vs single (Welch t-test on the aggregated reward)",
        "",
        f"| env | n | {arm} mean | single mean | difference | ratio | p-value |" + (" paper's ratio |" if paper else ""),
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |" + (" ---: |" if paper else ""),
    ]
    for env_id, n in sorted({(k[0], k[1]) for k in keys}):
        other, single = summary.get((env_id, n, arm)), summary.get((env_id, n, "single"))
        if other and single:
            a, b = other["aggregated_reward"], single["aggregated_reward"]
            ratio = f"{a['mean'] / b['mean']:.2f}" if a["mean"] > 0 and b["mean"] > 0 else "n/a"  # needs positive means
            p_value = welch_p_value(a["values"], b["values"])
            tested = "n/a (one seed)" if np.isnan(p_value) else f"{p_value:.3g}"  # the test needs two values per arm
            row = f"| {env_id} | {n} | {a['mean']:.4g} | {b['mean']:.4g} | {a['mean'] - b['mean']:.4g} | {ratio} | {tested} |"
            if paper:
                reported = PAPER_MULTI_OVER_SINGLE.get(n) if "MultiQuadNav" in env_id else None
                row += f" {reported:.2f} |" if reported else (" ~1 |" if n == 2 and "MultiQuadNav" in env_id else " |")
            out.append(row)
    return out


def plateau_lines(
    root: str | Path, runs: list[dict[str, Any]], key: str = "rollout/aggregated_reward", tolerance: float = 0.05
) -> list[str]:
    """
    Whether the learning curves flattened within the budget: per (env, n, critic), the training-time ``key`` over the
    budget's last tenth against the tenth before it, each run flat when that change is within ``tolerance`` of its
    gain over the whole run (the last tenth against the first); a linear rise changes by about 11% per tenth.
    """
    cells: dict[tuple[str, int, str], list[tuple[float, float, float]]] = defaultdict(list)
    for run in runs:
        rows = [row for row in progress_rows(Path(root) / _run_name(run)) if np.isfinite(row.get(key, np.nan))]
        if len(rows) < 10:
            continue
        steps, values = np.array([row["time/total_timesteps"] for row in rows]), np.array([row[key] for row in rows])
        end = steps[-1]
        last, before = values[steps > 0.9 * end].mean(), values[(steps > 0.8 * end) & (steps <= 0.9 * end)].mean()
        gain = last - values[steps <= 0.1 * end].mean()
        cells[(run["env_id"], run["n_drones"], run["critic"])].append((last, before, gain))
    lines = [
        f"### Learning curves at the end of the budget (training-time `{key}`)",
        "",
        f"| env | n | critic | last tenth | tenth before | change | gain over the run | flat (change within {tolerance:.0%} "
        "of the gain) |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    order = sorted(cells, key=lambda k: (k[0], k[1], CRITIC_ORDER.index(k[2]) if k[2] in CRITIC_ORDER else 9))
    for env_id, n, critic in order:
        cell = np.array(cells[(env_id, n, critic)])
        flat = int(np.sum(np.abs(cell[:, 0] - cell[:, 1]) <= tolerance * np.abs(cell[:, 2])))
        lines.append(
            f"| {env_id} | {n} | {critic} | {cell[:, 0].mean():.4g} | {cell[:, 1].mean():.4g} | "
            f"{(cell[:, 0] - cell[:, 1]).mean():+.4g} | {cell[:, 2].mean():+.4g} | {flat} of {len(cell)} seeds |"
        )
    return [*lines, ""]


def write_report(root: str | Path, out: str | Path, title: str | None = None) -> Path:
    """
    ``report.md`` (the tables) and, per env and n, learning curves of the aggregated reward, the similarity and the
    episode length (mean and spread over seeds, one line per critic) and radar plots, under ``out``.

    :param title: what the runs are (e.g. the grid's profile), in the report's heading
    :return: the path of ``report.md``
    """
    from sb3_multicritic.plots import plot_learning_curves_from_logs, plot_radar

    root, out = Path(root), Path(out)
    runs = collect(root)
    if not runs:
        raise FileNotFoundError(f"No complete run (metrics.json) below {root}")
    summary = summarize(runs)
    figures = []
    for env_id, n in sorted({(run["env_id"], run["n_drones"]) for run in runs}):
        by_critic: dict[str, list[list[dict[str, float]]]] = defaultdict(list)
        for run in runs:
            if (run["env_id"], run["n_drones"]) == (env_id, n):
                by_critic[run["critic"]].append(progress_rows(root / _run_name(run)))
        stem = f"{env_id.replace('/', '-')}_n{n}"
        for key, label in (
            ("rollout/aggregated_reward", "reward"),
            ("rollout/similarity", "similarity"),
            ("rollout/ep_len_mean", "episode_length"),
        ):
            path = out / "figures" / f"{stem}_{label}.png"
            if plot_learning_curves_from_logs(by_critic, key, path, title=f"{env_id}, n = {n}: {key}"):
                figures.append(path)
        for critic, logs in by_critic.items():
            rewards = [
                np.array([[row.get(f"rollout/ep_rew_{i}_mean", np.nan) for i in range(n)] for row in log]) for log in logs
            ]
            finite = [r[np.isfinite(r).all(axis=1)] for r in rewards]
            finite = [r for r in finite if len(r)]
            if finite:
                early, late = np.mean([r[0] for r in finite], axis=0), np.mean([r[-1] for r in finite], axis=0)
                figures.append(
                    plot_radar(early, late, out / "figures" / f"{stem}_{critic}_radar.png", title=f"n = {n}, {critic}")
                )
    lines = [f"# Results: {title}" if title else "# Results", "", *setup_lines(runs)]
    missing = incomplete(root)
    if missing:  # the tables cover complete runs only: say which are not
        lines += ["## Runs not in the tables", "", *(f"- `{name}`: {why}" for name, why in missing), ""]
    lines += ["## Tables", "", markdown_tables(summary), *plateau_lines(root, runs), "## Figures", ""]
    lines += [f"![{path.stem}](figures/{path.name})" for path in figures]
    out.mkdir(parents=True, exist_ok=True)
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def _run_name(run: dict[str, Any]) -> str:
    from sb3_multicritic.experiments.grid import RunSpec

    return RunSpec(run["env_id"], run["n_drones"], run["critic"], run["seed"], run["timesteps"]).name
