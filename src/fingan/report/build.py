"""Build a report: results -> per-object top-k means -> tests -> tables, figures, README under out_dir.

`run_report(cfg)` is what `python -m fingan.report` runs; `build_report(df, runs, out_dir, options)`
does the work on an in-memory results frame (tests build from hand-made frames). The same inputs
give byte-identical files: fixed orders, fixed float formats, no timestamps, reproducible PNGs.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig

from .. import results
from ..paths import display_path, resolve
from ..schemas import RankingLimits, ReportOptions, settings
from ..runtime import (
    atomic_path,
    atomic_write_text,
    git_revision,
    output_dir,
    seed_everything,
    write_run_record,
)
from . import calibration, figures, tables
from .aggregate import (
    check_summaries,
    dataset_labels,
    per_object_means,
    planner_budget_note,
    row_labels,
    select_top_k,
)
from .compare import PairedTest, metric, run_tests
from .inputs import (
    RunInfo,
    find_grasp_files,
    find_sim_files,
    load_frame,
    load_results,
    read_parquet_or_reason,
    run_folders,
)
from .pick import run_pick_report
from .readme import render_readme
from .stats import ZERO_METHODS

log = logging.getLogger(__name__)

# Files this stage owns in out_dir: stale ones from an earlier build are removed.
OWNED_PATTERNS = (
    "table*.md",
    "table*.tex",
    "statistics.*",
    "per_object.csv",
    "figure3_*.png",
    "best_grasps_*.png",
    "README.md",
)


@dataclass
class ReportResult:
    """What a build produced: `out_dir`, `files` written (sorted), `tables` by key, the `tests`,
    the `per_object` frame and `notes` (warnings shown in the README)."""

    out_dir: Path
    files: list[Path]
    tables: dict[str, tables.Table]
    tests: list[PairedTest]
    per_object: pd.DataFrame
    notes: list[str]


def _write(path: Path, text: str, written: list[Path]) -> None:
    atomic_write_text(path, text)
    written.append(path)


def check_options(opts: ReportOptions) -> None:
    """Refuse report options the tests or tables cannot use (ValueError naming the key): an unknown
    zero_method, ranking or metric, alpha outside (0, 1), top_k < 1."""
    if opts.zero_method not in ZERO_METHODS:
        raise ValueError(f"report.zero_method must be one of {ZERO_METHODS}, got {opts.zero_method!r}")
    if not 0 < opts.alpha < 1:
        raise ValueError(f"report.alpha must be in (0, 1), got {opts.alpha}")
    if opts.top_k < 1:
        raise ValueError(f"report.top_k must be >= 1, got {opts.top_k}")
    results.check_rank_by(opts.rank_by, "report.rank_by")
    for name in (
        *opts.table1_metrics,
        *opts.test_metrics,
        *opts.ablation_metrics,
        *opts.ablation_test_metrics,
    ):
        metric(name)


def build_report(
    df: pd.DataFrame,
    runs: list[RunInfo] | None,
    out_dir: str | os.PathLike,
    options: ReportOptions | None = None,
    *,
    summary_files: list[Path] | None = None,
    drawer: figures.GraspDrawer | None = None,
    run_dirs: dict | None = None,
    sim_df: pd.DataFrame | None = None,
    skipped_inputs: list[tuple[str, str]] | None = None,
    ranking: RankingLimits | None = None,
) -> ReportResult:
    """Build every table, figure and the README from a results frame (one row per grasp).

    `runs`: provenance for the README (None: one anonymous run). `drawer`: the best-grasp picture
    callable (default: fingan.hand.draw.draw_grasp when present). `sim_df`: simulated grasps
    (`python -m fingan.simulate`'s grasps_sim.parquet rows) for Table III; None: the rows of `df`
    that carry `sim_success`. `runs` may hold skipped runs (`RunInfo.skipped`) and `skipped_inputs`
    (file, reason) other unreadable inputs: the README lists both. `ranking`: the execution ranking's
    rule (`options.rank_by=execution`; default `RankingLimits()`).

    When the results mix friction coefficients, every block of Tables I-III, every test and every
    bold mark is within one μ (the dataset labels carry μ, `fingan.report.aggregate.dataset_labels`)."""
    # Before anything is written: writing into a tracked folder (reports/) would mark it dirty.
    report_revision = git_revision()
    # The README's command must name the folder actually written.
    opts = dataclasses.replace(options or ReportOptions(), out_dir=str(out_dir))
    check_options(opts)
    limits = ranking or RankingLimits()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    df = load_frame(df)
    if df.empty:
        raise ValueError("the results hold no grasps; nothing to report")
    runs = runs or [RunInfo(run="run", git_revision="unknown", n_rows=len(df))]
    sim = load_frame(sim_df) if sim_df is not None else None
    mixed_mu = len(set(df["mu"]) | (set(sim["mu"]) if sim is not None else set())) > 1
    labels_map = dataset_labels(df, mixed_mu)
    df["label"] = row_labels(df, labels_map)
    notes: list[str] = []

    per_obj = per_object_means(df, opts.top_k, opts.rank_by, limits)
    top = select_top_k(df, opts.top_k, opts.rank_by, limits)
    short = per_obj[per_obj["n_topk"] < opts.top_k]
    if len(short):
        notes.append(
            f"{len(short)} object(s) had fewer than {opts.top_k} grasps; their means use all they had: "
            + ", ".join(
                f"{r.method}/{r.variant}/{r.label}/{r.object} ({r.n_topk})" for r in short.itertuples()
            )
        )
    if opts.check_summary and summary_files:
        notes += check_summaries(
            df, summary_files, top_k=opts.top_k, rank_by=opts.rank_by, run_dirs=run_dirs, limits=limits
        )

    labels = tables.order_labels(per_obj["label"])
    variants = tables.order_variants(per_obj["variant"])
    tests = run_tests(
        per_obj,
        labels=labels,
        treatment=opts.treatment,
        baseline=opts.baseline,
        metrics=list(opts.test_metrics),
        ablation_method=opts.ablation_method,
        variants=variants,
        ablation_metrics=list(opts.ablation_test_metrics),
        zero_method=opts.zero_method,
        min_pairs=opts.min_pairs,
        full_variant=opts.full_variant,
        extra_baselines=list(opts.extra_baselines),
    )
    seen: set[tuple[str, str, str, str]] = set()
    for t in tests:
        if t.n_unpaired and (t.family, t.label, t.treatment, t.baseline) not in seen:
            seen.add((t.family, t.label, t.treatment, t.baseline))
            notes.append(
                f"{t.family} {t.label} {t.treatment} vs {t.baseline}: {t.n_unpaired} object(s) lack a "
                f"partner and are left out of the tests ({t.result.n_pairs} pairs)"
            )
    if mixed_mu:
        mus = sorted(
            set(df["mu"]) | (set(sim["mu"]) if sim is not None else set()),
            key=lambda m: float(m) if m else math.inf,
        )
        notes.append(
            f"results mix friction coefficients μ = {', '.join(m or 'not recorded' for m in mus)}: "
            "ε is only comparable at equal μ, so every table block, test and bold mark is within one μ "
            "(column groups '…, μ = …'); nothing is compared across μ"
        )

    tabs = {
        "table1": tables.table1(
            per_obj,
            tests,
            metrics=list(opts.table1_metrics),
            baseline=opts.baseline,
            treatment=opts.treatment,
            top_k=opts.top_k,
            friction=tables.friction_note(df),
            full_variant=opts.full_variant,
            ranking=results.ranking_text(opts.rank_by, limits),
            extra_baselines=list(opts.extra_baselines),
        ),
        "table2": tables.table2(
            per_obj,
            tests,
            ablation_method=opts.ablation_method,
            metrics=list(opts.ablation_metrics),
            test_metrics=list(opts.ablation_test_metrics),
            top_k=opts.top_k,
            full_variant=opts.full_variant,
            ranking=results.ranking_text(opts.rank_by, limits),
            reference_methods=list(opts.extra_baselines),
        ),
        "table3": tables.table3(
            _sim_frame(sim, labels_map, mixed_mu) if sim is not None else df,
            baseline=opts.baseline,
            treatment=opts.treatment,
        ),
        "calibration": tables.calibration_table(
            calibration.calibration_auc(sim) if sim is not None else pd.DataFrame()
        ),
        "statistics": tables.stats_table(
            tests, alpha=opts.alpha, zero_method=opts.zero_method, full_variant=opts.full_variant
        ),
    }
    budget = planner_budget_note(df, run_dirs, opts.baseline)
    if budget:
        for key in ("table1", "table3"):
            if not tabs[key].empty:
                tabs[key].notes.append(budget)
    if sim is not None and not tabs["table3"].empty:  # the analysis' μ is the simulation's friction
        tabs["table3"].notes.append(f"Friction (grasp analysis and simulation): {tables.friction_note(sim)}.")
    written: list[Path] = []
    for key, tab in tabs.items():
        _write(out / f"{key}.md", tables.to_markdown(tab), written)
        _write(out / f"{key}.tex", tables.to_latex(tab), written)
    _write(out / "statistics.csv", _stats_csv(tests, opts.alpha), written)
    with atomic_path(out / "per_object.csv") as tmp:
        per_obj.to_csv(tmp, index=False, float_format="%.10g", lineterminator="\n")
    written.append(out / "per_object.csv")
    if sim is not None and not tabs["calibration"].empty:
        with atomic_path(out / "calibration.csv") as tmp:
            calibration.calibration_bins(sim).to_csv(
                tmp, index=False, float_format="%.10g", lineterminator="\n"
            )
        written.append(out / "calibration.csv")

    figs: list[Path] = []
    if opts.figures:
        figs += figures.figure3(
            top,
            out,
            baseline=opts.baseline,
            treatment=opts.treatment,
            top_k=opts.top_k,
            full_variant=opts.full_variant,
            bins=opts.hist_bins,
        )
        pics, note = figures.best_grasp_pictures(
            top,
            out,
            baseline=opts.baseline,
            treatment=opts.treatment,
            draw=drawer,
            n_objects=opts.n_picture_objects,
            full_variant=opts.full_variant,
            run_dirs=run_dirs,
        )
        figs += pics
        if note:
            notes.append(note)
        cal = calibration.calibration_figure(sim, tables.METHOD_NAMES) if sim is not None else None
        if cal is not None:
            figs.append(figures.save_png(cal, out / "calibration.png"))
    written += figs

    readme = render_readme(
        tabs,
        figs=[f.name for f in figs],
        runs=runs,
        df=df,
        tests=tests,
        notes=notes,
        options=opts,
        ranking=limits,
        report_revision=report_revision,
        skipped_inputs=skipped_inputs or [],
    )
    _write(out / "README.md", readme, written)
    _remove_stale(out, written)
    return ReportResult(out, sorted(written), tabs, tests, per_obj, notes)


def _sim_frame(sim: pd.DataFrame, labels_map: dict, mixed_mu: bool) -> pd.DataFrame:
    """Simulated rows (normalised by load_frame) with the results frame's dataset labels."""
    extra = dataset_labels(sim, mixed_mu)
    sim = sim.copy()
    sim["label"] = [labels_map.get(k, extra[k]) for k in zip(sim["dataset"], sim["split"], sim["mu"])]
    return sim


def _stats_csv(tests: list[PairedTest], alpha: float) -> str:
    rows = [
        {
            "table": t.family,
            "dataset": t.label,
            "metric": t.metric,
            "treatment": t.treatment,
            "baseline": t.baseline,
            "alternative": t.result.alternative,
            "zero_method": t.result.zero_method,
            "n_pairs": t.result.n_pairs,
            "n_zero": t.result.n_zero,
            "n_used": t.result.n_used,
            "n_unpaired": t.n_unpaired,
            "statistic": t.result.statistic,
            "pvalue": t.result.pvalue,
            "method": t.result.method,
            "qvalue_bh": t.qvalue,
            "reject": t.reject(alpha),
            "reject_bh": t.reject_bh(alpha),
            "reason": t.result.reason,
        }
        for t in tests
    ]
    cols = [
        "table",
        "dataset",
        "metric",
        "treatment",
        "baseline",
        "alternative",
        "zero_method",
        "n_pairs",
        "n_zero",
        "n_used",
        "n_unpaired",
        "statistic",
        "pvalue",
        "method",
        "qvalue_bh",
        "reject",
        "reject_bh",
        "reason",
    ]
    return pd.DataFrame(rows, columns=cols).to_csv(index=False, float_format="%.10g", lineterminator="\n")


def _remove_stale(out: Path, written: list[Path]) -> None:
    keep = {p.resolve() for p in written}
    for pattern in OWNED_PATTERNS:
        for p in sorted(out.glob(pattern)):
            if p.is_file() and p.resolve() not in keep:
                p.unlink()


def run_report(cfg: DictConfig) -> ReportResult:
    """`python -m fingan.report`: load the evaluation outputs named by `cfg.report`, build the report
    into `cfg.report.out_dir` (null: this run's output folder, never the committed reports/ unless
    named), and write `run.json` into this run's output folder."""
    seed_everything(int(cfg.get("seed", 0)))
    opts = ReportOptions.from_cfg(cfg.report)
    check_options(opts)  # before any input is read
    if opts.pick_inputs:
        if opts.inputs or opts.sweep_dir or opts.sim_inputs:
            raise ValueError(
                "report.pick_inputs makes a pick report of its own: build it in its own report.out_dir, "
                "without report.inputs / sweep_dir / sim_inputs"
            )
        run_dir = output_dir(cfg)
        files = run_pick_report(list(opts.pick_inputs), opts.out_dir or run_dir)
        write_run_record(
            cfg, run_dir, {"pick_inputs": list(opts.pick_inputs), "files": [p.name for p in files]}
        )
        print(
            f"report: the pick report in {opts.out_dir or run_dir}/ (README.md, pick_table.md, figure1.png)"
        )
        return ReportResult(Path(opts.out_dir or run_dir), sorted(files), {}, [], pd.DataFrame(), [])
    files = find_grasp_files(opts.inputs, opts.sweep_dir)
    root = resolve(opts.sweep_dir, must_exist=False) if opts.sweep_dir and not opts.inputs else None
    df, runs = load_results(files, root=root)
    skipped_dirs = {run_folders(files, root)[r.run] for r in runs if r.skipped}
    summaries = [
        f.parent / "summary.csv"
        for f in files
        if (f.parent / "summary.csv").is_file() and f.parent not in skipped_dirs
    ]

    sim_frames, skipped_inputs = [], []
    for f in find_sim_files(opts.sim_inputs):
        frame, why = read_parquet_or_reason(f)
        if frame is None:
            skipped_inputs.append((display_path(f), why))
        else:
            sim_frames.append(frame)
    sim_df = pd.concat(sim_frames, ignore_index=True) if sim_frames else None
    run_dir = output_dir(cfg)
    result = build_report(
        df,
        runs,
        opts.out_dir or run_dir,
        opts,
        summary_files=summaries,
        run_dirs=run_folders(files, root),
        sim_df=sim_df,
        skipped_inputs=skipped_inputs,
        ranking=settings(RankingLimits, cfg.get("ranking")),
    )
    metrics: dict[str, Any] = {
        "n_runs": sum(not r.skipped for r in runs),
        "skipped_runs": [r.run for r in runs if r.skipped],
        "skipped_inputs": [p for p, _ in skipped_inputs],
        "n_grasps": int(len(df)),
        "n_objects": int(len(result.per_object)),
        "n_tests": len(result.tests),
        "n_reject": sum(t.reject(opts.alpha) for t in result.tests),
        "n_reject_bh": sum(t.reject_bh(opts.alpha) for t in result.tests),
        "out_dir": str(result.out_dir),
        "files": [p.name for p in result.files],
        "command": opts.command(),
    }
    write_run_record(cfg, run_dir, metrics)
    print(
        f"report: tables and figures in {result.out_dir}/ (README.md, table1.md, table2.md, table3.md, statistics.md)"
    )
    return result
