"""Training runs side by side, read from MLflow: differing params against eval figures.

``compare_runs(client, ids)`` takes the children of a multirun parent (one id with children) or
a list of run ids, and returns a :class:`Comparison`:

- ``table``: one row per run: its differing params, then the eval figures:
  ``first_clean_lap_min`` (the first eval holding a clean lap), ``ratio_at_<m>`` (the best clean
  lap so far / the reference lap at minute m), ``best_ratio``, ``consistency`` (the mean share
  of eval cars with a clean lap over the last 5 evals) and ``updates_per_s`` (median while
  training);
- ``by_setting``: the same figures as medians over the seeds of each setting (rows that differ
  only in their seeds), with the seed count;
- ``curves``: per run, the eval minutes against the best-so-far ratio and the off-course time.

A missing figure (no clean lap yet) is ``NaN``; a median counts it as the worst value.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from sophy.core.errors import SophyInputError

SEED_PARAMS = ("seed", "algo.seed", "replay.seed")
#: Params of a run's length rather than its setting: shown per run, not grouped by.
LENGTH_PARAMS = ("trainer.max_minutes", "trainer.max_epochs")
#: Params that differ between any two runs without being a setting.
IGNORED_PARAMS = ("resume", "run_name")
FIGURES_LOWER_BETTER = ("first_clean_lap_min", "best_ratio")


@dataclass
class RunCurves:
    minutes: np.ndarray
    ratio: np.ndarray  # each eval's best clean lap / reference (NaN: none)
    best_so_far_ratio: np.ndarray
    off_course_s: np.ndarray
    clean_share: np.ndarray


@dataclass
class Comparison:
    parent_id: str | None
    table: pd.DataFrame
    by_setting: pd.DataFrame
    curves: dict[str, RunCurves] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)


def sweep_parent_of(client, folder: str) -> str:
    """The parent run of the sweep whose Hydra folder is ``folder`` (``runs/multirun/<stamp>``),
    found by the folder the parent was tagged with (``run_store.create_sweep_parent``): the same
    folder once both are resolved, or else the one parent whose folder has the same stamp."""
    want = Path(folder).resolve()
    tagged = []
    for exp in client.search_experiments():
        tagged += client.search_runs([exp.experiment_id], f"tags.`sophy.sweep` LIKE '%{want.name}'")
    same = [r for r in tagged if Path(r.data.tags["sophy.sweep"]).resolve() == want]
    named = [r for r in tagged if Path(r.data.tags["sophy.sweep"]).name == want.name]
    found = same or (named if len(named) == 1 else [])
    if len(found) != 1:
        why = "no sweep ran there" if not tagged else f"{len(found) or len(named)} sweeps match it"
        raise SophyInputError(f"compare: {folder!r} is a folder, but no one sweep's parent run names it ({why})")
    return found[0].info.run_id


def resolve(client, ids: list[str]):
    """(parent id or None, runs): one id with children, or a sweep's folder, gives its children;
    else the ids' runs."""
    if not ids:
        raise SophyInputError("compare: give a sweep's folder, a multirun parent run id or two or more run ids")
    if len(ids) == 1 and Path(ids[0]).is_dir():
        ids = [sweep_parent_of(client, ids[0])]
    runs = []
    for run_id in ids:
        from mlflow.exceptions import MlflowException

        try:
            runs.append(client.get_run(run_id))
        except MlflowException:
            raise SophyInputError(f"compare: no MLflow run {run_id!r}") from None
    if len(runs) == 1:
        parent = runs[0]
        children = client.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'",
                                      order_by=["attributes.start_time ASC"])
        if not children:
            raise SophyInputError(f"compare: run {ids[0]} has no child runs; give a multirun parent or several run ids")
        return parent.info.run_id, list(children)
    return None, runs


def _history(client, run_id: str, key: str) -> dict[tuple[int, int], float]:
    return {(m.step, m.timestamp): m.value for m in client.get_metric_history(run_id, key)}


def run_curves(client, run_id: str) -> RunCurves:
    """Every eval of a run, keyed by the sink call that logged it (same step, same timestamp)."""
    minutes = _history(client, run_id, "eval.minutes") or _history(client, run_id, "time.minutes")
    off = _history(client, run_id, "eval.off_course_s")
    keys = sorted((k for k in off if k in minutes), key=lambda k: minutes[k])
    lap = _history(client, run_id, "eval.best_lap_ratio")
    ratio = _history(client, run_id, "eval.best_lap_so_far_ratio")
    share = _history(client, run_id, "eval.clean_share")
    return RunCurves(
        minutes=np.array([minutes[k] for k in keys]),
        ratio=np.array([lap.get(k, np.nan) for k in keys]),
        best_so_far_ratio=np.array([ratio.get(k, np.nan) for k in keys]),
        off_course_s=np.array([off[k] for k in keys]),
        clean_share=np.array([share.get(k, np.nan) for k in keys]),
    )


def figures(curves: RunCurves, updates_per_s: list[float], marks_min: tuple[float, ...], last_evals: int = 5) -> dict:
    clean = np.isfinite(curves.best_so_far_ratio)
    out = {"first_clean_lap_min": float(curves.minutes[clean][0]) if clean.any() else np.nan}
    for m in marks_min:
        upto = clean & (curves.minutes <= m + 1e-9)
        out[f"ratio_at_{m:g}"] = float(curves.best_so_far_ratio[upto].min()) if upto.any() else np.nan
    out["best_ratio"] = float(curves.best_so_far_ratio[clean].min()) if clean.any() else np.nan
    tail = curves.clean_share[np.isfinite(curves.clean_share)][-last_evals:]
    out["consistency"] = float(tail.mean()) if tail.size else np.nan
    rates = [r for r in updates_per_s if r > 0]
    out["updates_per_s"] = float(np.median(rates)) if rates else np.nan
    out["evals"] = int(curves.minutes.size)
    return out


def differing_params(runs) -> list[str]:
    """Params with two or more values among the runs that logged them (a key that older runs
    lack, with one value in the rest, is not a difference)."""
    keys = sorted(set().union(*(r.data.params for r in runs)))
    return [k for k in keys if k not in IGNORED_PARAMS
            and len({r.data.params[k] for r in runs if k in r.data.params}) > 1]


def compare_runs(client, ids: list[str], marks_min: tuple[float, ...] = (10.0, 20.0, 30.0)) -> Comparison:
    parent_id, runs = resolve(client, ids)
    params = differing_params(runs)
    rows, curves, labels = [], {}, {}
    for r in runs:
        rid = r.info.run_id
        c = run_curves(client, rid)
        rates = [m.value for m in client.get_metric_history(rid, "train.updates_per_s")]
        shown = [k for k in params if k not in SEED_PARAMS[1:]]  # the run seed stands for the derived ones
        label = ", ".join(f"{k.split('.')[-1]}={r.data.params.get(k)}" for k in shown) or rid[:8]
        curves[rid], labels[rid] = c, label
        rows.append({"run": rid[:8], **{k: r.data.params.get(k) for k in params}, **figures(c, rates, marks_min)})
    table = pd.DataFrame(rows)
    return Comparison(parent_id, table, by_setting(table, params), curves, labels)


def by_setting(table: pd.DataFrame, params: list[str]) -> pd.DataFrame:
    """Medians over the seeds of each setting; NaN counts as worst (inf for lap figures, 0 for
    consistency), so a setting where one of two seeds never lapped shows its worse half."""
    setting = [p for p in params if p not in SEED_PARAMS + LENGTH_PARAMS]
    figure_cols = [c for c in table.columns if c not in ("run", *params)]
    worst = table[figure_cols].copy()
    for c in figure_cols:
        if c == "consistency":
            worst[c] = worst[c].fillna(0.0)
        elif c.startswith(("ratio_at_", *FIGURES_LOWER_BETTER)):
            worst[c] = worst[c].fillna(np.inf)
    worst[setting] = table[setting]
    if setting:
        grouped = worst.groupby(setting, dropna=False, sort=False)
        out = grouped[figure_cols].median().reset_index()
        out.insert(len(setting), "seeds", grouped.size().to_numpy())
    else:
        out = worst[figure_cols].median().to_frame().T
        out.insert(0, "seeds", len(table))
    return out.replace(np.inf, np.nan)


def plot(comparison: Comparison, path: Path) -> Path:
    from sophy.reports.training_plots import competence_curves

    return competence_curves({comparison.labels[rid]: {"minutes": c.minutes, "ratio": c.ratio,
                                                       "off_course_s": c.off_course_s}
                              for rid, c in comparison.curves.items()}, path)


def write(comparison: Comparison, folder: Path) -> list[Path]:
    """``compare.csv``, ``compare_by_setting.csv``, ``compare.md`` and ``compare.png`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    comparison.table.to_csv(folder / "compare.csv", index=False)
    comparison.by_setting.to_csv(folder / "compare_by_setting.csv", index=False)
    text = "\n\n".join(["## runs", _markdown(comparison.table), "## by setting (median over seeds)",
                        _markdown(comparison.by_setting)])
    (folder / "compare.md").write_text(text + "\n")
    plot(comparison, folder / "compare.png")
    return [folder / n for n in ("compare.csv", "compare_by_setting.csv", "compare.md", "compare.png")]


def _markdown(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    fmt = lambda v: "-" if isinstance(v, float) and not np.isfinite(v) else (f"{v:.3f}" if isinstance(v, float) else str(v))  # noqa: E731
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)
