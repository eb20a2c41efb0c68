"""The paper's tables and figures from a results folder written by :func:`~sb3_multicritic.experiments.grid.run_grid`."""

import json
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from sb3_multicritic.common.metrics import similarity
from sb3_multicritic.common.type_aliases import CRITIC_MODES
from sb3_multicritic.tools.run_folders import progress_rows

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


#: The paper's own metric: the mean training-time aggregated reward over the last tenth of the training.
PAPER_METRIC_KEY = "rollout/aggregated_reward"
#: The bootstrap of the ratio intervals: resamples, confidence level, and the seed of ``numpy.random.default_rng``.
BOOTSTRAP_RESAMPLES, CONFIDENCE, BOOTSTRAP_SEED = 10_000, 0.95, 0


def last_tenth_mean(rows: list[dict[str, float]], key: str = PAPER_METRIC_KEY) -> float:
    """The mean of ``key`` over the logged rows of the last tenth of a run's steps (NaN without such rows)."""
    rows = [row for row in rows if np.isfinite(row.get(key, np.nan)) and "time/total_timesteps" in row]
    if not rows:
        return float("nan")
    end = rows[-1]["time/total_timesteps"]
    return float(np.mean([row[key] for row in rows if row["time/total_timesteps"] > 0.9 * end]))


def per_episode_similarity(run: dict[str, Any]) -> float:
    """The mean over a run's evaluation episodes of each episode's similarity (NaN without ``episode_returns``)."""
    episodes = run.get("episode_returns") or []
    return float(np.mean([similarity(returns) for returns in episodes])) if episodes else float("nan")


def _spread(values: list[float]) -> dict[str, Any]:
    """Mean, sample standard deviation (NaN for one value), min, max of the finite ``values``, and the values."""
    array = np.asarray([value for value in values if np.isfinite(value)], dtype=np.float64)
    if not len(array):
        return dict(mean=float("nan"), sd=float("nan"), min=float("nan"), max=float("nan"), values=[])
    return dict(
        mean=float(array.mean()),
        sd=float(array.std(ddof=1)) if len(array) > 1 else float("nan"),
        min=float(array.min()),
        max=float(array.max()),
        values=array.tolist(),
    )


def _machine_name(run: dict[str, Any]) -> str:
    machine = run.get("machine") or {}
    return machine.get("cpu_model") or machine.get("platform") or "unknown"


def summarize(
    runs: list[dict[str, Any]], root: str | Path | None = None, pool_precisions: bool = False
) -> dict[tuple[str, int, str], dict[str, Any]]:
    """
    Per (env, n, critic): the aggregated reward of the deterministic evaluation (mean, sample SD, min, max over
    seeds), the paper's metric (:func:`last_tenth_mean` of each run's log below ``root``; NaN without ``root``), the
    similarity of the mean return vector and the mean of the per-episode similarities, the rates, and the precision
    and machines of the runs (:func:`~sb3_multicritic.tools.provenance.recorded_precision`).

    :param pool_precisions: allow a cell whose runs trained in different precisions
    :raises ValueError: naming the cells that mix precisions, unless ``pool_precisions``
    """
    from sb3_multicritic.tools.provenance import recorded_precision

    cells: dict[tuple[str, int, str], list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        cells[(run["env_id"], run["n_drones"], run["critic"])].append(run)
    summary = {}
    for key, cell in cells.items():
        precisions = Counter(recorded_precision(run) for run in cell)
        last_tenths = [last_tenth_mean(progress_rows(Path(root) / _run_name(run))) if root else np.nan for run in cell]
        summary[key] = dict(
            aggregated_reward=_spread([run["aggregated_reward"] for run in cell]),
            last_tenth=_spread(last_tenths),
            similarity=_spread([run["similarity"] for run in cell]),
            similarity_per_episode=_spread([per_episode_similarity(run) for run in cell]),
            seeds=len(cell),
            iterations=float(np.mean([run["iterations"] for run in cell])),
            success_rate=float(np.mean([run["success_rate"] for run in cell])),
            collision_rate=float(np.mean([run["collision_rate"] for run in cell])),
            at_target_rate=float(np.mean([run.get("at_target_rate", np.nan) for run in cell])),
            precisions=dict(precisions),
            machines=dict(Counter(_machine_name(run) for run in cell)),
        )
    mixed = sorted(
        f"{env} n = {n} {critic} ({dict(summary[(env, n, critic)]['precisions'])})"
        for env, n, critic in summary
        if len(summary[(env, n, critic)]["precisions"]) > 1
    )
    if mixed and not pool_precisions:
        raise ValueError(
            f"{len(mixed)} cell(s) mix runs of different precision ({'; '.join(mixed[:3])}"
            f"{'; ...' if len(mixed) > 3 else ''}); the report pools them only when told to "
            "(--pool-precisions), and then says so in its header"
        )
    return summary


def _machine_line(m: dict[str, Any]) -> str:
    """A run's machine record as the setup lists it (runs whose records differ only in what it leaves out count as
    one machine)."""
    return (
        f"{m['platform']}"
        + (f", {m['cpu_model']}" if m.get("cpu_model") else "")
        + f", {m['cpus']} CPUs, Python {m['python']}, "
        f"torch {m['torch']}, Stable-Baselines3 {m['stable_baselines3']}, Gymnasium {m['gymnasium']}"
        + {True: ", native bfloat16", False: ", no native bfloat16 (mixed_precision hidden layers in float32)"}.get(
            m.get("native_bfloat16"), ""
        )
        + (f", {m['torch_threads']} torch threads per run" if m.get("torch_threads", 1) > 1 else "")
    )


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
    by_hyperparams: dict[str, set[str]] = defaultdict(set)
    for run in runs:
        by_hyperparams[json.dumps(run["hyperparams"], sort_keys=True)].add(run["critic"])
    for hyperparams, critics in sorted(by_hyperparams.items()):
        arms = "every critic" if len(by_hyperparams) == 1 else ", ".join(sorted(critics, key=_critic_rank))
        lines.append(f"- Hyperparameters ({arms}): `{hyperparams}`.")
    env_kwargs = {json.dumps(run.get("env_kwargs") or {}, sort_keys=True) for run in runs} - {"{}"}
    lines += [f"- Env arguments besides the number of drones: `{e}`." for e in sorted(env_kwargs)]
    walls = [run["wall_seconds"] for run in runs if "wall_seconds" in run]
    if walls:
        lines.append(
            f"- Wall time of each run's last attempt: {sum(walls) / 3600:.2f} h in all (median {np.median(walls):.0f} s "
            "per run, one core each unless its machine says more threads; a resumed run's earlier attempts are not in it, "
            "the cost table has every step)."
        )
    machines = Counter(_machine_line(run["machine"]) for run in runs if "machine" in run)
    for described, count in sorted(machines.items()):
        lines.append(f"- Machine ({count} {'run' if count == 1 else 'runs'}): {described}.")
    return [*lines, ""]


def welch_p_value(a: list[float], b: list[float]) -> float:
    """Two-sided Welch t-test p-value of two samples (NaN when a sample has fewer than two values)."""
    from scipy import stats

    if len(a) < 2 or len(b) < 2:
        return float("nan")
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def mann_whitney_p_value(a: list[float], b: list[float]) -> float:
    """Two-sided Mann-Whitney U test p-value (scipy's exact method for small samples without ties; NaN when a sample
    is empty). At 5 seeds against 5 its floor is 2/252 = 0.0079."""
    from scipy import stats

    if not len(a) or not len(b):
        return float("nan")
    return float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)


def bootstrap_ratio_interval(
    a: list[float], b: list[float], resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float]:
    """
    The 95% percentile bootstrap interval of ``mean(a) / mean(b)``: the seeds of each arm resampled with replacement
    within the arm, ``resamples`` times (``numpy.random.default_rng(seed)`` draws all of ``a``'s indices, then all of
    ``b``'s); NaN when a resampled mean of ``b`` is not positive (the ratio of reward means needs positive means).
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    rng = np.random.default_rng(seed)
    means_a = a[rng.integers(0, len(a), (resamples, len(a)))].mean(axis=1)
    means_b = b[rng.integers(0, len(b), (resamples, len(b)))].mean(axis=1)
    if np.any(means_b <= 0):
        return float("nan"), float("nan")
    tail = 100 * (1 - CONFIDENCE) / 2
    low, high = np.percentile(means_a / means_b, [tail, 100 - tail])
    return float(low), float(high)


def _p(value: float) -> str:
    return "n/a" if np.isnan(value) else f"{value:.3g}"


def _critic_rank(critic: str) -> int:
    return CRITIC_ORDER.index(critic) if critic in CRITIC_ORDER else len(CRITIC_ORDER)


def _sort_key(key: tuple[str, int, str]) -> tuple[str, int, int]:
    return key[0], key[1], _critic_rank(key[2])


def _cell_row(key: tuple[str, int, str], cell: dict[str, Any], numbers: tuple[float, ...], *extra: str) -> str:
    """
    A cell's table row: env, n, critic, seeds, then ``numbers`` to 4 significant digits (``n/a`` where undefined, as
    the SD of one seed) and ``extra`` as given.
    """
    values = ["n/a" if np.isnan(number) else f"{number:.4g}" for number in numbers] + list(extra)
    return f"| {key[0]} | {key[1]} | {key[2]} | {cell['seeds']} | " + " | ".join(values) + " |"


def markdown_tables(summary: dict[tuple[str, int, str], dict[str, Any]]) -> str:
    """Tables I and II of the paper (aggregated reward, similarity), the rates, the precision and machines of each
    cell, and every arm against single and against multi (:func:`ratio_table`)."""
    keys = sorted(summary, key=_sort_key)
    out = [
        "### Aggregated reward (over seeds; SD is the sample standard deviation)",
        "",
        "Final: the deterministic evaluation of the final model (the episodes per run are in the setup); last tenth: "
        "the paper's metric, the mean training-time aggregated reward over the last tenth of the training.",
        "",
        "| env | n | critic | seeds | final mean | final SD | min | max | last tenth mean | last tenth SD | iterations |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for key in keys:
        m, t = summary[key]["aggregated_reward"], summary[key]["last_tenth"]
        cells = (m["mean"], m["sd"], m["min"], m["max"], t["mean"], t["sd"])
        out.append(_cell_row(key, summary[key], cells, f"{summary[key]['iterations']:.0f}"))
    out += [
        "",
        "### Similarity (over seeds)",
        "",
        "Of the mean return vector (the paper's definition over a window of episodes), and the mean over episodes of "
        "each episode's similarity.",
        "",
        "| env | n | critic | seeds | of the mean vector | SD | per episode | SD |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for key in keys:
        m, e = summary[key]["similarity"], summary[key]["similarity_per_episode"]
        out.append(_cell_row(key, summary[key], (m["mean"], m["sd"], e["mean"], e["sd"])))
    out += [
        "",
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
    out += [
        "",
        "### Precision and machine of each cell",
        "",
        "The precision the hidden layers ran in, as each run recorded it (`unknown`: a run from before the record whose "
        "machine record does not say), and the CPUs.",
        "",
        "| env | n | critic | precision | machines |",
        "| --- | ---: | --- | --- | --- |",
    ]
    for key in keys:
        s = summary[key]
        precisions = ", ".join(f"{name} {count}" for name, count in sorted(s["precisions"].items()))
        machines = ", ".join(f"{name} ({count})" for name, count in sorted(s["machines"].items()))
        out.append(f"| {key[0]} | {key[1]} | {key[2]} | {precisions} | {machines} |")
    for arm, baseline in RATIO_PAIRS:
        table = ratio_table(summary, keys, arm, baseline)
        if table:
            out += ["", *table]
    return "\n".join(out) + "\n"


#: The ratios of the report: every arm against single, and multi against the other per-agent critics.
RATIO_PAIRS = (("hybrid", "single"), ("multi", "single"), ("shared", "single"), ("multi", "hybrid"), ("multi", "shared"))


def ratio_table(
    summary: dict[tuple[str, int, str], dict[str, Any]], keys: list[tuple[str, int, str]], arm: str, baseline: str
) -> list[str]:
    """
    The rows of ``arm`` against ``baseline`` per (env, n) where both have runs: the means of the final aggregated
    reward, their difference, their ratio with its 95% bootstrap interval (:func:`bootstrap_ratio_interval`; both
    means positive), the Welch t-test's and the Mann-Whitney U test's p-values, and for multi / single on the
    navigation env the paper's ratio. Empty when no (env, n) has both.
    """
    paper = (arm, baseline) == ("multi", "single")
    rows = []
    for env_id, n in sorted({(k[0], k[1]) for k in keys}):
        other, base = summary.get((env_id, n, arm)), summary.get((env_id, n, baseline))
        if not (other and base):
            continue
        a, b = other["aggregated_reward"], base["aggregated_reward"]
        positive = a["mean"] > 0 and b["mean"] > 0
        ratio = f"{a['mean'] / b['mean']:.2f}" if positive else "n/a"
        low, high = bootstrap_ratio_interval(a["values"], b["values"]) if positive else (np.nan, np.nan)
        interval = "n/a" if np.isnan(low) else f"{low:.2f} to {high:.2f}"
        welch = welch_p_value(a["values"], b["values"])
        row = (
            f"| {env_id} | {n} | {a['mean']:.4g} | {b['mean']:.4g} | {a['mean'] - b['mean']:.4g} | {ratio} | {interval} | "
            f"{'n/a (one seed)' if np.isnan(welch) else _p(welch)} | {_p(mann_whitney_p_value(a['values'], b['values']))} |"
        )
        if paper:
            reported = PAPER_MULTI_OVER_SINGLE.get(n) if "MultiQuadNav" in env_id else None
            row += f" {reported:.2f} |" if reported else (" ~1 |" if n == 2 and "MultiQuadNav" in env_id else " |")
        rows.append(row)
    if not rows:
        return []
    return [
        f"### {arm} / {baseline} (final aggregated reward; ratio of the means, its 95% bootstrap interval, two-sided tests)",
        "",
        f"| env | n | {arm} mean | {baseline} mean | difference | ratio | 95% CI | Welch p | Mann-Whitney p |"
        + (" paper's ratio |" if paper else ""),
        "| --- | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: |" + (" ---: |" if paper else ""),
        *rows,
    ]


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
    order = sorted(cells, key=_sort_key)
    for env_id, n, critic in order:
        cell = np.array(cells[(env_id, n, critic)])
        flat = int(np.sum(np.abs(cell[:, 0] - cell[:, 1]) <= tolerance * np.abs(cell[:, 2])))
        lines.append(
            f"| {env_id} | {n} | {critic} | {cell[:, 0].mean():.4g} | {cell[:, 1].mean():.4g} | "
            f"{(cell[:, 0] - cell[:, 1]).mean():+.4g} | {cell[:, 2].mean():+.4g} | {flat} of {len(cell)} seeds |"
        )
    return [*lines, ""]


def training_rate(rows: list[dict[str, float]], window: float = 60.0) -> float:
    """
    A run's training steps/s from its log: the median, over its logged rows, of the steps over the seconds from the
    row to the first later row of the same attempt at least ``window`` seconds on (SB3 logs whole seconds; a
    resumed attempt's clock starts at 0), so that time the process spent stopped (paused, the machine asleep) does
    not count; NaN without such a pair.
    """
    timed = [(row["time/total_timesteps"], row["time/time_elapsed"]) for row in rows if "time/time_elapsed" in row]
    rates = []
    for index, (steps, elapsed) in enumerate(timed):
        for later_steps, later_elapsed in timed[index + 1 :]:
            if later_elapsed < elapsed:  # the next attempt
                break
            if later_elapsed - elapsed >= window:
                rates.append((later_steps - steps) / (later_elapsed - elapsed))
                break
    return float(np.median(rates)) if rates else float("nan")


def cost_lines(root: str | Path, runs: list[dict[str, Any]]) -> list[str]:
    """
    What each cell cost: per run its steps/s (:func:`training_rate`) and the core-hours its steps take at that rate
    (one core per torch thread, ``machine.torch_threads``; one where a run does not record it); per cell the
    core-hours summed and the median steps/s. Empty when no run has such a log.
    """
    cells: dict[tuple[str, int, str], list[tuple[float, float]]] = defaultdict(list)
    for run in runs:
        rows = progress_rows(Path(root) / _run_name(run))
        rate = training_rate(rows)
        if np.isfinite(rate):
            steps = rows[-1].get("time/total_timesteps", run["num_timesteps"])
            cores = (run.get("machine") or {}).get("torch_threads", 1)
            cells[(run["env_id"], run["n_drones"], run["critic"])].append((cores * steps / rate, rate))
    if not cells:
        return []
    lines = [
        "## Cost",
        "",
        "Per cell: the core-hours its runs trained (each run's steps at its median logged steps/s, a core per torch",
        "thread; time stopped and the evaluation not included) and the median of the runs' steps/s. Runs shared their",
        "machine with other work (and a run with two threads trains faster than one with one), so the steps/s compare",
        "arms only roughly; `benchmarks/bench_train.py` measures them side by side.",
        "",
        "| env | n | critic | runs | core-hours | median steps/s |",
        "| --- | ---: | --- | ---: | ---: | ---: |",
    ]
    for key in sorted(cells, key=_sort_key):
        cell = cells[key]
        hours, rate = sum(seconds for seconds, _ in cell) / 3600, float(np.median([rate for _, rate in cell]))
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {len(cell)} | {hours:.2f} | {rate:,.0f} |")
    return [*lines, ""]


JOIN_KEY, DRIFT_KEY = "train/join_explained_variance", "train/absent_value_drift"


def join_quality_lines(root: str | Path, runs: list[dict[str, Any]]) -> list[str]:
    """
    For runs of fleets that change (:func:`quad_envs.fleet_dynamics.fleet_changes` of their env arguments; logs with
    ``train/join_explained_variance``): per cell, over the last tenth of training (:func:`last_tenth_mean`), how well
    the value heads predict the return where their drone appears (the mean over heads, and its range over the
    heads), and how far an update moved the values of drones absent from the whole rollout, each as mean ± sample SD
    over seeds. Empty for other runs (a fixed fleet logs the value quality at its episodes' starts too).
    """
    from quad_envs.fleet_dynamics import fleet_changes

    cells: dict[tuple[str, int, str], list[list[dict[str, float]]]] = defaultdict(list)
    per_present: dict[tuple[str, int, str], list[float]] = defaultdict(list)
    for run in (run for run in runs if fleet_changes(run.get("env_kwargs") or {})):
        rows, key = progress_rows(Path(root) / _run_name(run)), (run["env_id"], run["n_drones"], run["critic"])
        if any(JOIN_KEY in row for row in rows):
            cells[key].append(rows)
        if run.get("mean_present"):
            per_present[key].append(run["aggregated_reward"] / run["mean_present"])
    if not cells:
        return []
    lines = [
        "## Fleets that change: reward per drone present, value quality where drones appear",
        "",
        "Per run over the last tenth of training: `train/join_explained_variance` (how well each value head predicts its",
        "drone's return at the steps where the drone joins or comes back, over a rollout; the mean over heads, and the",
        "lowest and highest head, each the mean over seeds) and `train/absent_value_drift` (how far an update moved the",
        "values of the drones absent from the whole rollout, in the reward's units). The evaluation's aggregated reward",
        "over the mean number of drones present (`mean_present`). Mean ± sample SD over seeds; a single critic has one",
        "value head and no such log.",
        "",
        "| env | n | critic | seeds | reward per drone present | join explained variance | lowest head | highest head "
        "| absent value drift |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key in sorted(set(cells) | set(per_present), key=_sort_key):
        logs, n = cells.get(key, []), key[1]
        quality, drift = (
            _spread([last_tenth_mean(rows, JOIN_KEY) for rows in logs]),
            _spread([last_tenth_mean(rows, DRIFT_KEY) for rows in logs]),
        )
        heads = np.array([[last_tenth_mean(rows, f"{JOIN_KEY}_{i}") for i in range(n)] for rows in logs]).reshape(-1, n)
        per_head = np.nanmean(heads, axis=0) if np.isfinite(heads).any() else np.full(n, np.nan)
        reward = _mean_sd(_spread(per_present.get(key, [])))
        seeds = max(len(logs), len(per_present.get(key, [])))
        finite = per_head[np.isfinite(per_head)]
        low, high = (f"{finite.min():.3f}", f"{finite.max():.3f}") if len(finite) else ("n/a", "n/a")
        lines.append(
            f"| {key[0]} | {n} | {key[2]} | {seeds} | {reward} | {_mean_sd(quality)} | {low} | {high} | {_mean_sd(drift)} |"
        )
    return [*lines, ""]


def completeness_lines(runs: list[dict[str, Any]], profile: str) -> list[str]:
    """
    The runs of a grid profile (:data:`~sb3_multicritic.experiments.grid.PROFILES`) against the complete runs: per
    (n, critic) cell the seeds complete at the profile's budget and the missing ones, and the precisions and
    ``normalize_value`` settings the complete runs recorded ("not recorded" for a run from before the record).
    """
    from sb3_multicritic.experiments.grid import PROFILES, budget_per_fleet, describe_budget

    settings = PROFILES[profile]
    seeds = list(range(settings["seeds"]))
    budgets = budget_per_fleet(settings["timesteps"], settings["n_drones"])
    done = {
        (run["n_drones"], run["critic"], run["seed"]): run
        for run in runs
        if run["env_id"] == settings["env_id"]
        and run["n_drones"] in budgets
        and run.get("num_timesteps", run["timesteps"]) >= budgets[run["n_drones"]]
    }
    rows, total = [], 0
    for n in settings["n_drones"]:
        for critic in settings["critics"]:
            have = [done[(n, critic, seed)] for seed in seeds if (n, critic, seed) in done]
            missing = [seed for seed in seeds if (n, critic, seed) not in done]
            total += len(have)

            def recorded(key: str) -> str:
                counts = Counter(str(run.get(key, "not recorded")) for run in have)
                return ", ".join(f"{value} ({count})" for value, count in sorted(counts.items())) or "-"

            gaps = ", ".join(map(str, missing)) or "none"
            rows.append(
                f"| {n} | {critic} | {len(have)} of {len(seeds)} | {gaps} | {recorded('precision')} | "
                f"{recorded('normalize_value')} |"
            )
    expected = len(settings["n_drones"]) * len(settings["critics"]) * len(seeds)
    return [
        f"## Completeness against the `{profile}` profile",
        "",
        f"{total} of {expected} runs complete at {describe_budget(settings['timesteps'])} steps (seeds "
        f"{seeds[0]}-{seeds[-1]} per cell), with the precision and value normalization each complete run recorded "
        "(runs: their count).",
        "",
        "| n | critic | complete | missing seeds | precision | normalize_value |",
        "| ---: | --- | ---: | --- | --- | --- |",
        *rows,
        "",
    ]


def _mean_sd(spread: dict[str, Any]) -> str:
    if not np.isfinite(spread["mean"]):
        return "n/a"
    return f"{spread['mean']:.3f} ± {spread['sd']:.3f}" if np.isfinite(spread["sd"]) else f"{spread['mean']:.3f}"


def write_report(
    root: str | Path,
    out: str | Path,
    title: str | None = None,
    pool_precisions: bool = False,
    profile: str | None = None,
) -> Path:
    """
    ``report.md`` (the tables) and, per env and n, learning curves of the aggregated reward, the similarity and the
    episode length (mean and spread over seeds, one line per critic) and radar plots, under ``out``.

    :param title: what the runs are (e.g. the grid's profile), in the report's heading
    :param pool_precisions: pool runs of different precision in one cell (:func:`summarize`), said in the header
    :param profile: the grid profile the runs belong to: the report opens with its completeness
        (:func:`completeness_lines`)
    :return: the path of ``report.md``
    """
    from sb3_multicritic.plots import plot_learning_curves_from_logs, plot_radar

    root, out = Path(root), Path(out)
    runs = collect(root)
    if not runs:
        raise FileNotFoundError(f"No complete run (metrics.json) below {root}")
    summary = summarize(runs, root, pool_precisions)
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
    lines = [f"# Results: {title}" if title else "# Results", ""]
    if any(len(cell["precisions"]) > 1 for cell in summary.values()):
        lines += [
            "**Precision pooled**: some cells hold runs of different precisions (the table *Precision and machine of "
            "each cell* says which); this report was written with `--pool-precisions`.",
            "",
        ]
    lines += completeness_lines(runs, profile) if profile else []
    lines += setup_lines(runs)
    missing = incomplete(root)
    if missing:  # the tables cover complete runs only: say which are not
        lines += ["## Runs not in the tables", "", *(f"- `{name}`: {why}" for name, why in missing), ""]
    lines += ["## Tables", "", markdown_tables(summary), *plateau_lines(root, runs), *join_quality_lines(root, runs)]
    lines += cost_lines(root, runs)
    lines += ["## Figures", ""]
    lines += [f"![{path.stem}](figures/{path.name})" for path in figures]
    out.mkdir(parents=True, exist_ok=True)
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def thin_logs(root: str | Path, train_every: int = 10) -> list[Path]:
    """Thin (:func:`~sb3_multicritic.tools.run_folders.thin_log`) the ``progress.csv`` of every complete run
    (``metrics.json``) below ``root``, for committing; the report reads the thinned logs as it read the full ones.

    :return: the thinned logs
    """
    from sb3_multicritic.tools.run_folders import thin_log

    return [
        thin_log(log, train_every)
        for metrics in sorted(Path(root).glob("**/metrics.json"))
        for log in sorted(metrics.parent.glob("logs/attempt_*/progress.csv"))
    ]


def _run_name(run: dict[str, Any]) -> str:
    from sb3_multicritic.experiments.grid import RunSpec

    return RunSpec(run["env_id"], run["n_drones"], run["critic"], run["seed"], run["timesteps"]).name
