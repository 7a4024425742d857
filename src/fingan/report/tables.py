"""Tables I–III and the statistics table, as data (`Table`) and rendered to Markdown and LaTeX.

Cells carry their display text (one fixed float format per metric) and a `bold` flag; the best
value is chosen on the *displayed* (rounded) means so that a tie on the page is bolded on both
sides. LaTeX uses booktabs rules and escapes the few Unicode symbols the tables use.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass, field

import pandas as pd

from ..results import error_rows
from .compare import METRICS, PairedTest, metric, table1_baselines
from .stats import ZERO_METHOD_DOC, paired_success_test, wilson_interval

METHOD_NAMES = {
    "annealing": "Annealing",
    "multifingan": "Multi-FinGAN",
    "heuristic": "Heuristic (first contact)",
    "untrained": "Untrained Multi-FinGAN",
}
DATASET_NAMES = {"ycb": "YCB", "egad": "EGAD", "random_urdfs": "random URDFs"}
VARIANT_ORDER = ["none", "no_int", "no_cont", "no_orient", "no_disc"]
DATASET_ORDER = ["ycb", "egad"]
DASH = "—"


@dataclass(frozen=True)
class Cell:
    """Display text (Unicode; LaTeX escaping happens on render), bold flag and the number behind it."""

    text: str
    bold: bool = False
    value: float | None = None


@dataclass
class Table:
    """`columns` (k,) header cells; `groups` [(group label, span)] over the columns for a second
    header row (None = none); `rows` lists of k cells; `notes` lines printed under the table;
    `empty` replaces the table with one line when there is nothing to show."""

    key: str
    title: str
    columns: list[str]
    rows: list[list[Cell]] = field(default_factory=list)
    groups: list[tuple[str, int]] | None = None
    notes: list[str] = field(default_factory=list)
    empty: str | None = None

    def cell(self, row: int, col: str | int, group: str | None = None) -> Cell:
        """The cell in data row `row` under column `col` (name within `group`, or index)."""
        if isinstance(col, int):
            return self.rows[row][col]
        return self.rows[row][self.column_index(col, group)]

    def column_index(self, col: str, group: str | None = None) -> int:
        spans = self._column_groups()
        for i, name in enumerate(self.columns):
            if name == col and (group is None or spans[i] == group):
                return i
        raise KeyError(f"no column {col!r}" + (f" in group {group!r}" if group else "") + f" in {self.key}")

    def row_index(self, first_cell: str) -> int:
        for i, r in enumerate(self.rows):
            if r[0].text == first_cell:
                return i
        raise KeyError(f"no row {first_cell!r} in {self.key}")

    def _column_groups(self) -> list[str | None]:
        if not self.groups:
            return [None] * len(self.columns)
        out: list[str | None] = []
        for name, span in self.groups:
            out.extend([name or None] * span)
        return out


# ----------------------------------------------------------------------------- formatting


def fmt(x: float | None, decimals: int) -> str:
    """Fixed-point text; nan -> '—'; never '-0.00'."""
    if x is None or not math.isfinite(x):
        return DASH
    s = f"{x:.{decimals}f}"
    return s[1:] if s.startswith("-") and float(s) == 0 else s


def fmt_p(p: float) -> str:
    """p-values: 4 decimals down to 0.001, then 3 significant digits in scientific notation."""
    if p is None or not math.isfinite(p):
        return DASH
    return f"{p:.4f}" if p >= 1e-3 else f"{p:.2e}"


def mean_std_cell(values: pd.Series, decimals: int) -> Cell:
    v = values.dropna().to_numpy(dtype=float)
    if v.size == 0:
        return Cell(DASH)
    mean = float(v.mean())
    if v.size == 1:
        return Cell(fmt(mean, decimals), value=mean)
    return Cell(f"{fmt(mean, decimals)} ± {fmt(float(v.std(ddof=1)), decimals)}", value=mean)


def bold_best(cells: list[Cell], higher: bool, decimals: int) -> list[Cell]:
    """Bold the best of `cells` by their rounded values (all tied best are bolded); needs >= 2 numbers."""
    vals = [
        round(c.value, decimals) if c.value is not None and math.isfinite(c.value) else None for c in cells
    ]
    finite = [v for v in vals if v is not None]
    if len(finite) < 2:
        return cells
    best = max(finite) if higher else min(finite)
    return [Cell(c.text, True, c.value) if v is not None and v == best else c for c, v in zip(cells, vals)]


def method_name(m: str) -> str:
    return METHOD_NAMES.get(m, m)


def variant_name(v: str) -> str:
    return "none (full)" if v == "none" else v


def parse_label(label: str) -> tuple[str, str, str | None]:
    """A dataset label "<dataset>[:<split>][@<mu>]" (`fingan.report.aggregate.dataset_labels`) ->
    (dataset, split or "", mu: None when the label carries no μ, "?" when μ was not recorded)."""
    rest, at, mu = label.partition("@")
    ds, _, split = rest.partition(":")
    return ds, split, (mu if at else None)


def label_name(label: str) -> str:
    ds, split, mu = parse_label(label)
    name = DATASET_NAMES.get(ds, ds)
    name = f"{name} ({split})" if split else name
    if mu is not None:
        name += ", μ not recorded" if mu == "?" else f", μ = {mu}"
    return name


def order_labels(labels) -> list[str]:
    def key(label):
        ds, split, mu = parse_label(label)
        return (
            DATASET_ORDER.index(ds) if ds in DATASET_ORDER else len(DATASET_ORDER),
            ds,
            split,
            float(mu) if mu not in (None, "?") else math.inf,
        )

    return sorted(set(labels), key=key)


def order_methods(methods, first: list[str]) -> list[str]:
    methods = set(methods)
    return [m for m in first if m in methods] + sorted(methods - set(first))


def order_variants(variants) -> list[str]:
    variants = set(variants)
    return [v for v in VARIANT_ORDER if v in variants] + sorted(variants - set(VARIANT_ORDER))


def test_cell(t: PairedTest | None) -> Cell:
    if t is None:
        return Cell(DASH)
    return Cell(f"{fmt_p(t.result.pvalue)} (n={t.result.n_pairs})", value=t.result.pvalue)


def friction_note(df: pd.DataFrame) -> str:
    mus = sorted({float(m) for m in df["friction"].dropna().unique()}) if "friction" in df else []
    return ("μ = " + ", ".join(f"{m:g}" for m in mus)) if mus else "μ not recorded"


# ----------------------------------------------------------------------------- tables


def table1(
    per_obj: pd.DataFrame,
    tests: list[PairedTest],
    *,
    metrics: list[str],
    baseline: str,
    treatment: str,
    top_k: int,
    friction: str = "",
    full_variant: str = "none",
    ranking: str = "ε",
    extra_baselines: tuple[str, ...] | list[str] = (),
) -> Table:
    """Table I: rows = metrics (+ objects), columns = dataset × method (+ per dataset one p (n pairs)
    column per tested baseline present beside the treatment: "p (n pairs)" for `baseline`,
    "p vs <method> (n pairs)" for each of `extra_baselines`); cells mean ± sample std over objects
    of the per-object top-k means."""
    full = per_obj[per_obj["variant"] == full_variant]
    labels = order_labels(full["label"])
    bases = table1_baselines(baseline, extra_baselines, treatment)
    by_key = {(t.label, t.baseline, t.metric): t for t in tests if t.family == "Table I"}
    columns, groups, blocks = ["metric"], [("", 1)], []
    for label in labels:
        methods = order_methods(full.loc[full["label"] == label, "method"], [*bases, treatment])
        tested = [b for b in bases if b in methods] if treatment in methods else []
        blocks.append((label, methods, tested))
        columns += [method_name(m) for m in methods] + [
            "p (n pairs)" if b == baseline else f"p vs {method_name(b)} (n pairs)" for b in tested
        ]
        groups.append((label_name(label), len(methods) + len(tested)))
    table = Table(
        "table1", f"Table I: top-{top_k} means per object, mean ± std over objects", columns, groups=groups
    )
    if full.empty:
        table.empty = "No full-model results in the inputs: Table I needs evaluation runs."
        return table
    for m in metrics:
        spec = metric(m)
        label_text = spec.label + (f", {friction}" if m == "epsilon" and friction else "")
        row = [Cell(label_text)]
        for label, methods, tested in blocks:
            here = full[full["label"] == label]
            cells = [
                mean_std_cell(here.loc[here["method"] == meth, spec.column], spec.decimals)
                for meth in methods
            ]
            row += bold_best(cells, spec.higher, spec.decimals)
            row += [test_cell(by_key.get((label, b, m))) for b in tested]
        table.rows.append(row)
    row = [Cell("objects")]
    for label, methods, tested in blocks:
        here = full[full["label"] == label]
        row += [
            Cell(str(int((here["method"] == meth).sum())), value=float((here["method"] == meth).sum()))
            for meth in methods
        ]
        for b in tested:
            ts = [t for t in tests if t.family == "Table I" and t.label == label and t.baseline == b]
            row.append(Cell(f"{ts[0].result.n_pairs} pairs" if ts else DASH))
    table.rows.append(row)
    table.notes.append(
        f"Per object: mean of its {top_k} best grasps by {ranking} over all views (time: mean over views). "
        "Cells: mean ± sample std (ddof = 1) over objects; best per dataset and row in bold "
        "(higher ε, legacy ε and force-closure rate; lower interpenetration and time)."
    )
    shown = [b for b in bases if any(b in tested for _, _, tested in blocks)]
    if shown:
        table.notes.append(
            f"p: one-sided paired Wilcoxon signed-rank over objects, {method_name(treatment)} vs "
            + ", ".join(method_name(b) for b in shown)
            + " (one column each); see the statistics table for the method, BH q-values and decisions."
        )
    return table


def table2(
    per_obj: pd.DataFrame,
    tests: list[PairedTest],
    *,
    ablation_method: str,
    metrics: list[str],
    test_metrics: list[str],
    top_k: int,
    full_variant: str = "none",
    ranking: str = "ε",
    reference_methods: tuple[str, ...] | list[str] = (),
) -> Table:
    """Table II: rows = loss variants of `ablation_method`, columns per dataset = metrics + one p (n pairs)
    column per tested metric (full model vs that row's variant); best per column in bold. Then one
    reference row per method of `reference_methods` (e.g. the planner and the non-learned samplers)
    with results on those datasets: the same metric cells, not bolded, no test."""
    abl = per_obj[per_obj["method"] == ablation_method]
    labels = [
        lb
        for lb in order_labels(abl["label"])
        if (abl.loc[abl["label"] == lb, "variant"] != full_variant).any()
    ]
    columns, groups = ["variant"], [("", 1)]
    by_key = {(t.label, t.baseline, t.metric): t for t in tests if t.family == "Table II"}
    for label in labels:
        columns += [metric(m).label for m in metrics] + [
            f"p {metric(m).label.split(' (')[0]} (n)" for m in test_metrics
        ]
        groups.append((label_name(label), len(metrics) + len(test_metrics)))
    table = Table(
        "table2",
        f"Table II: loss ablation of {method_name(ablation_method)} (top-{top_k} means)",
        columns,
        groups=groups,
    )
    if not labels:
        table.empty = (
            f"No ablation results in the inputs (no {ablation_method} runs with a variant other than "
            f"{full_variant!r}): run sweeps/loss_ablation.yaml and evaluate its checkpoints."
        )
        return table
    variants = order_variants(abl.loc[abl["label"].isin(labels), "variant"])
    grid: dict[tuple[str, str], list[Cell]] = {}
    for label in labels:
        here = abl[abl["label"] == label]
        for m in metrics:
            spec = metric(m)
            cells = [
                mean_std_cell(here.loc[here["variant"] == v, spec.column], spec.decimals) for v in variants
            ]
            for v, c in zip(variants, bold_best(cells, spec.higher, spec.decimals)):
                grid[(v, f"{label}/{m}")] = [c]
    for v in variants:
        row = [Cell(variant_name(v))]
        for label in labels:
            row += [grid[(v, f"{label}/{m}")][0] for m in metrics]
            row += [
                Cell(DASH) if v == full_variant else test_cell(by_key.get((label, v, m)))
                for m in test_metrics
            ]
        table.rows.append(row)
    refs = per_obj[(per_obj["variant"] == full_variant) & per_obj["label"].isin(labels)]
    shown = [
        r for r in dict.fromkeys(reference_methods) if r != ablation_method and (refs["method"] == r).any()
    ]
    for r in shown:
        row = [Cell(f"{method_name(r)} (reference)")]
        for label in labels:
            here = refs[(refs["label"] == label) & (refs["method"] == r)]
            row += [mean_std_cell(here[metric(m).column], metric(m).decimals) for m in metrics]
            row += [Cell(DASH) for _ in test_metrics]
        table.rows.append(row)
    table.notes.append(
        f"Cells: mean ± sample std over objects of per-object top-{top_k} means by {ranking}; best per column in bold. "
        "p: one-sided paired Wilcoxon over objects, full model better than the row's variant."
        + (" Reference rows: other methods on the same objects, not bolded, not tested." if shown else "")
    )
    return table


def table3(df: pd.DataFrame, *, baseline: str, treatment: str) -> Table:
    """Table III: simulated grasp success per dataset × method (× variant, × protocol) with a 95% Wilson
    interval, over every grasp with a `sim_success` value; rows that could not be simulated (`sim_error`)
    are counted in `errors` and left out of grasps, successes and the rate. One line when there are none."""
    columns = [
        "dataset",
        "method",
        "protocol",
        "engine",
        "grasps simulated",
        "objects",
        "grasps",
        "errors",
        "successes",
        "success rate",
        "95% Wilson CI",
        "top failure reason",
        "sim time per grasp (s)",
    ]
    table = Table("table3", "Table III: grasp success in simulation", columns)
    if "sim_success" not in df.columns or df["sim_success"].isna().all():
        table.empty = (
            "No simulation results in the inputs (no sim_success column): Table III appears once "
            "the simulation stage adds sim_success to grasps.parquet."
        )
        return table
    sim = df[df["sim_success"].notna()].copy()
    sim["sim_success"] = sim["sim_success"].astype(bool)
    sim["_error"] = error_rows(sim)
    sim["sim_protocol"] = sim["sim_protocol"].fillna("").astype(str) if "sim_protocol" in sim else ""
    sim["sim_reason"] = sim["sim_reason"].fillna("").astype(str) if "sim_reason" in sim else ""
    # engine and selection ("execution top-1": which grasps were simulated) of fingan.simulate
    sim["sim_engine"] = (
        sim["sim_engine"].fillna("pybullet").astype(str) if "sim_engine" in sim else "pybullet"
    )
    sim["selected_by"] = sim["selected_by"].fillna("").astype(str) if "selected_by" in sim else ""
    for label in order_labels(sim["label"]):
        here = sim[sim["label"] == label]
        rows, cells = [], []
        for meth in order_methods(here["method"], [baseline, treatment]):
            hm = here[here["method"] == meth]
            for v in order_variants(hm["variant"]):
                hv = hm[hm["variant"] == v]
                for proto, engine, sel in sorted(
                    set(zip(hv["sim_protocol"], hv["sim_engine"], hv["selected_by"]))
                ):
                    g_all = hv[
                        (hv["sim_protocol"] == proto)
                        & (hv["sim_engine"] == engine)
                        & (hv["selected_by"] == sel)
                    ]
                    g = g_all[~g_all["_error"]]
                    n, k = len(g), int(g["sim_success"].sum())
                    lo, hi = wilson_interval(k, n)
                    fails = Counter(r for r in g.loc[~g["sim_success"], "sim_reason"] if r)
                    top = min(fails.items(), key=lambda kv: (-kv[1], kv[0])) if fails else None
                    name = method_name(meth) + ("" if v == "none" else f" ({v})")
                    rows.append(
                        [
                            Cell(label_name(label)),
                            Cell(name),
                            Cell(proto or DASH),
                            Cell(engine),
                            Cell(sel or "not recorded"),
                            Cell(str(g["object"].nunique())),
                            Cell(str(n)),
                            Cell(str(int(g_all["_error"].sum()))),
                            Cell(str(k)),
                        ]
                    )
                    rate = Cell(fmt(k / n, 3), value=k / n) if n else Cell(DASH)
                    ci = Cell(f"[{fmt(lo, 3)}, {fmt(hi, 3)}]") if n else Cell(DASH)
                    wall = g["sim_time_s"].astype(float) if "sim_time_s" in g else pd.Series(dtype=float)
                    wall_cell = Cell(fmt(wall.mean(), 2)) if wall.notna().any() else Cell(DASH)
                    cells.append((rate, ci, Cell(f"{top[0]} ({top[1]})" if top else DASH), wall_cell))
        rates = bold_best([c[0] for c in cells], True, 3)
        for r, c, rate in zip(rows, cells, rates):
            table.rows.append(r + [rate, c[1], c[2], c[3]])
    table.notes.append(
        "Over every grasp the simulation stage executed (rows with sim_success); errors: rows that "
        "could not be simulated (sim_error: bad pose, joints outside the hand's limits, unknown "
        "object), not counted in grasps or the rate. Grasps simulated: the ranking and the number per "
        "object that chose them (fingan.simulate rank_by and top_k). Wilson score interval at 95%; "
        "best rate per dataset in bold. Sim time per grasp: mean wall time of one simulated grasp "
        "(sim_time_s; one process per core)."
    )
    return table


PICK_SHAPE_NAMES = {
    "true_mesh": "true mesh",
    "cnn": "3D CNN",
    "mirror": "mirrored",
    "none": "partial (no completion)",
}


def _mean_cell(values: pd.Series, decimals: int) -> Cell:
    v = pd.to_numeric(values, errors="coerce").dropna()
    return Cell(fmt(float(v.mean()), decimals), value=float(v.mean())) if len(v) else Cell(DASH)


def _pick_groups(work: pd.DataFrame) -> tuple[list[tuple[str, pd.DataFrame]], list[str]]:
    """The pick tables' blocks: [(dataset label, its rows)] (and "all" with more than one dataset),
    and the shapes in table order (completions first, the true mesh last)."""
    groups = [(DATASET_NAMES.get(d, d), work[work["dataset"] == d]) for d in sorted(work["dataset"].unique())]
    if len(groups) > 1:
        groups.append(("all", work))
    shapes = [s for s in ("cnn", "mirror", "none", "true_mesh") if s in set(work["shape"])]
    shapes += sorted(set(work["shape"]) - set(shapes))
    return groups, shapes


def pick_table(df: pd.DataFrame, *, ranking: str, setup: str) -> Table:
    """Table III in the paper's form (the pick test, `fingan.evaluation.pick`): per dataset (and all
    datasets together), shape the grasps were planned on and method: objects, successes over the picks
    that ran (errors apart), the rate with its 95% Wilson interval, the mean shape-completion time
    (completing the cloud into a mesh) and grasp-object build time (SDF, samples), the mean
    grasp-evaluation time (generating and scoring the grasps), the mean time of the table fit and the
    reachability test, the completed shape's IoU and Chamfer distance against the true mesh, and the most common
    failure. `ranking`: how the executed grasp was chosen; `setup`: grasps, planner budget, protocol."""
    columns = [
        "dataset",
        "shape",
        "method",
        "objects",
        "successes",
        "success rate",
        "95% Wilson CI",
        "completion time (s)",
        "object build time (s)",
        "grasp evaluation time (s)",
        "table fit time (s)",
        "shape IoU",
        "Chamfer (mm)",
        "errors",
        "top failure",
    ]
    table = Table(
        "pick", "Table III (the paper's form): one RGB-D view, completion, grasp, execution", columns
    )
    if df.empty:
        table.empty = "No pick results: run `python -m fingan.pick`."
        return table
    work = df.copy()
    work["sim_reason"] = work["sim_reason"].fillna("").astype(str)
    work["_error"] = work["sim_reason"] == "error"
    work["sim_success"] = work["sim_success"].fillna(False).astype(bool)
    groups, shapes = _pick_groups(work)
    for label, here in groups:
        rows, rates = [], []
        for shape in shapes:
            hs = here[here["shape"] == shape]
            for meth in order_methods(hs["method"], ["multifingan", "annealing"]):
                g_all = hs[hs["method"] == meth]
                g = g_all[~g_all["_error"]]
                n, k = len(g), int(g["sim_success"].sum())
                lo, hi = wilson_interval(k, n)
                fails = Counter(r for r in g.loc[~g["sim_success"], "sim_reason"] if r)
                top = min(fails.items(), key=lambda kv: (-kv[1], kv[0])) if fails else None
                rates.append(Cell(fmt(k / n, 3), value=k / n) if n else Cell(DASH))
                rows.append(
                    [
                        Cell(label),
                        Cell(PICK_SHAPE_NAMES.get(shape, shape)),
                        Cell(method_name(meth)),
                        Cell(str(g_all["object"].nunique())),
                        Cell(f"{k}/{n}"),
                        None,
                        Cell(f"[{fmt(lo, 3)}, {fmt(hi, 3)}]") if n else Cell(DASH),
                        _mean_cell(g["complete_s"], 2) if shape != "true_mesh" else Cell(DASH),
                        _mean_cell(g["build_s"], 2),
                        _mean_cell(g["grasp_s"], 2),
                        _mean_cell(g["reach_s"], 2),
                        _mean_cell(g["shape_iou"], 3) if shape != "true_mesh" else Cell(DASH),
                        _mean_cell(g["chamfer_mm"], 1) if shape != "true_mesh" else Cell(DASH),
                        Cell(str(int(g_all["_error"].sum()))),
                        Cell(f"{top[0]} ({top[1]})" if top else DASH),
                    ]
                )
        for r, rate in zip(rows, bold_best(rates, True, 3)):
            r[5] = rate
            table.rows.append(r)
    table.notes.append(
        f"One pick per object, shape and method: the executed grasp is {ranking}. {setup} "
        "Failures: the simulator's reasons, perception_failed (segmentation, completion or the grasp "
        "object failed), no_grasp (no reachable admissible grasp); errors (the planner, network or "
        "simulator raised) are not counted. Completion time: completing the segmented cloud into a mesh; "
        "object build: the grasp object of the shape (SDF, surface samples); grasp evaluation time: "
        "generating and scoring the grasps; table fit: fitting them above the table and the "
        "reachability test. "
        "Shape IoU / Chamfer: the completed shape against the true mesh. Wilson score interval at 95%; "
        "best rate per dataset in bold."
    )
    return table


def pick_pairs_table(df: pd.DataFrame, treatment: str = "multifingan", baseline: str = "annealing") -> Table:
    """The pick test's outcomes paired by object: per dataset (and all), shape: objects where both
    methods' picks ran (errors apart), both held, only `treatment` held, only `baseline` held, neither,
    and the exact one-sided McNemar p (`stats.paired_success_test`, H1: `treatment` holds more often)."""
    t_name, b_name = method_name(treatment), method_name(baseline)
    columns = ["dataset", "shape", "objects", "both held", f"only {t_name}", f"only {b_name}", "neither", "p"]
    table = Table("pick_pairs", f"Pick outcomes paired by object: {t_name} vs {b_name}", columns)
    work = df[df["method"].isin([treatment, baseline])].copy()
    work = work[work["sim_reason"].fillna("").astype(str) != "error"]
    if work.empty or set(work["method"]) != {treatment, baseline}:
        table.empty = f"No objects picked by both {t_name} and {b_name}."
        return table
    work["sim_success"] = work["sim_success"].fillna(False).astype(bool)
    groups, shapes = _pick_groups(work)
    for label, here in groups:
        for shape in shapes:
            wide = here[here["shape"] == shape].pivot_table(
                index=["dataset", "object"], columns="method", values="sim_success", aggfunc="first"
            )
            wide = wide.dropna()
            if wide.empty or treatment not in wide or baseline not in wide:
                continue
            a, b = wide[treatment].astype(bool).to_numpy(), wide[baseline].astype(bool).to_numpy()
            n10, n01, p = paired_success_test(a, b)
            table.rows.append(
                [
                    Cell(label),
                    Cell(PICK_SHAPE_NAMES.get(shape, shape)),
                    Cell(str(len(wide))),
                    Cell(str(int((a & b).sum()))),
                    Cell(str(n10)),
                    Cell(str(n01)),
                    Cell(str(int((~a & ~b).sum()))),
                    Cell(DASH if math.isnan(p) else fmt_p(p), value=p),
                ]
            )
    table.notes.append(
        "Objects where both methods' picks ran (errors apart), by who held. p: exact one-sided McNemar "
        f"test (the binomial tail of the discordant objects at 1/2), H1: {t_name} holds more often."
    )
    return table


def calibration_table(auc: pd.DataFrame) -> Table:
    """The calibration summary: per method, engine and protocol the simulated grasps, their success
    rate and the AUC of each analytic predictor for success (`fingan.report.calibration`)."""
    from_cols = [c for c in auc.columns if c.startswith("auc_")] if len(auc) else []
    names = {
        "auc_epsilon": "AUC ε",
        "auc_required_force_n": "AUC required force",
        "auc_penetration_depth_mm": "AUC penetration depth",
    }
    columns = [
        "method",
        "engine",
        "protocol",
        "grasps",
        "success rate",
        *(names.get(c, c) for c in from_cols),
    ]
    table = Table("calibration", "Calibration: analytic scores as predictors of simulated success", columns)
    if auc.empty:
        table.empty = "No simulation results in the inputs: the calibration needs simulated grasps."
        return table
    for r in auc.itertuples(index=False):
        rec = r._asdict()
        table.rows.append(
            [
                Cell(method_name(rec["method"])),
                Cell(rec["sim_engine"]),
                Cell(rec["sim_protocol"] or DASH),
                Cell(str(rec["n"])),
                Cell(fmt(rec["success_rate"], 3), value=rec["success_rate"]),
                *(Cell(fmt(rec[c], 2), value=rec[c]) for c in from_cols),
            ]
        )
    table.notes.append(
        "AUC: the probability that a random simulated success scores better than a random failure "
        "(ties one half); 0.5 = the score tells nothing, 1 = it separates them. Required force = m g / ε "
        "and penetration depth count lower as better. Per-bin success rates: calibration.csv and "
        "calibration.png."
    )
    return table


def stats_table(
    tests: list[PairedTest], *, alpha: float, zero_method: str, full_variant: str = "none"
) -> Table:
    """Every test of the family: H1, pairs, zeros, W+, p and its method, BH q, decisions at `alpha`."""
    columns = [
        "table",
        "dataset",
        "metric",
        "H1",
        "n pairs",
        "zero diffs",
        "unpaired",
        "W+",
        "p",
        "p method",
        "BH q",
        "p ≤ α",
        "BH q ≤ α",
        "note",
    ]
    table = Table(
        "statistics",
        f"Statistics: one-sided paired Wilcoxon signed-rank tests over objects "
        f"(α = {alpha:g}, zero_method = {zero_method})",
        columns,
    )
    if not tests:
        table.empty = (
            "No paired tests: the inputs hold no pair of compared methods or variants on a common dataset."
        )
        return table
    for t in tests:
        r = t.result
        h1 = (
            t.hypothesis.replace(f"{full_variant} ", "full ", 1)
            if t.family == "Table II"
            else f"{method_name(t.treatment)} {'>' if METRICS[t.metric].higher else '<'} {method_name(t.baseline)}"
        )
        notes = [r.reason] if r.reason else []
        if r.method == "exact" and r.min_p > alpha:
            notes.append(
                f"α unreachable: smallest exact p with {r.n_pairs - r.n_zero} non-zero pairs is {r.min_p:.3g}"
            )
        table.rows.append(
            [
                Cell(t.family),
                Cell(label_name(t.label)),
                Cell(METRICS[t.metric].label),
                Cell(h1),
                Cell(str(r.n_pairs), value=r.n_pairs),
                Cell(str(r.n_zero)),
                Cell(str(t.n_unpaired)),
                Cell(fmt(r.statistic, 1), value=r.statistic),
                Cell(fmt_p(r.pvalue), value=r.pvalue),
                Cell(r.method),
                Cell(fmt_p(t.qvalue), value=t.qvalue),
                Cell("yes" if t.reject(alpha) else "no"),
                Cell("yes" if t.reject_bh(alpha) else "no"),
                Cell("; ".join(notes) or DASH),
            ]
        )
    table.notes.append(
        f"d = first − second per object (pairs: inner join on object); alternative from the metric's "
        f"direction. zero_method = {zero_method}: {ZERO_METHOD_DOC[zero_method]}. "
        "p method: exact null distribution of W+ when the ranked differences have no ties and no "
        "ranked zeros (n ≤ 50), else the normal approximation with tie correction, no continuity "
        "correction. All differences zero: p = 1. BH q: Benjamini–Hochberg over all tests listed."
    )
    return table


# ----------------------------------------------------------------------------- rendering

_LATEX_SUBS = [
    ("\\", r"\textbackslash{}"),
    ("&", r"\&"),
    ("%", r"\%"),
    ("$", r"\$"),
    ("#", r"\#"),
    ("_", r"\_"),
    ("{", r"\{"),
    ("}", r"\}"),
    ("~", r"\textasciitilde{}"),
    ("^", r"\textasciicircum{}"),
    ("|", r"\textbar{}"),
]
_LATEX_UNICODE = {
    "±": r"$\pm$",
    "ε": r"$\epsilon$",
    "μ": r"$\mu$",
    "α": r"$\alpha$",
    "³": r"$^3$",
    "–": "--",
    "—": "---",
    "≤": r"$\le$",
    "−": "$-$",
    ">": r"$>$",
    "<": r"$<$",
    "×": r"$\times$",
}


def latex_escape(text: str) -> str:
    out = []
    for ch in text:
        if ch in _LATEX_UNICODE:
            out.append(_LATEX_UNICODE[ch])
            continue
        for a, b in _LATEX_SUBS:
            if ch == a:
                ch = b
                break
        out.append(ch)
    return "".join(out)


_NUMERIC = re.compile(r"^(\*\*)?[-+\d.\[(]")


def column_alignment(table: Table) -> list[str]:
    """'l' for the first and any text column, 'r' for columns whose cells all look like numbers."""
    out = ["l"]
    for j in range(1, len(table.columns)):
        texts = [r[j].text for r in table.rows if r[j].text != DASH]
        out.append("r" if texts and all(_NUMERIC.match(t) for t in texts) else "l")
    return out


def _md_escape(text: str) -> str:
    return text.replace("|", r"\|")


def to_markdown(table: Table, heading_level: int = 3) -> str:
    """GitHub Markdown: a heading, the table (group names prefixed to column names) and notes."""
    lines = [f"{'#' * heading_level} {table.title}", ""]
    if table.empty:
        return "\n".join(lines + [table.empty, ""])
    groups = table._column_groups()
    header = [(f"{g} · {c}" if g else c) for g, c in zip(groups, table.columns)]
    lines.append("| " + " | ".join(_md_escape(h) for h in header) + " |")
    lines.append("|" + "|".join(":---" if a == "l" else "---:" for a in column_alignment(table)) + "|")
    for row in table.rows:
        texts = [(f"**{c.text}**" if c.bold else c.text) for c in row]
        lines.append("| " + " | ".join(_md_escape(t) for t in texts) + " |")
    lines.append("")
    lines += [f"{n}" for n in table.notes]
    if table.notes:
        lines.append("")
    return "\n".join(lines)


def to_latex(table: Table) -> str:
    """A booktabs `table` environment; bold via \\textbf; notes as a footnote-size paragraph."""
    cap = latex_escape(table.title)
    if table.empty:
        return f"% {cap}\n% {latex_escape(table.empty)}\n"
    lines = [
        r"\begin{table}[t]",
        r"\centering",
        r"\small",
        f"\\caption{{{cap}}}",
        f"\\label{{tab:{table.key}}}",
        r"\begin{tabular}{" + "".join(column_alignment(table)) + "}",
        r"\toprule",
    ]
    if table.groups and any(g for g, _ in table.groups):
        cells, rules, start = [], [], 1
        for name, span in table.groups:
            if name:
                cells.append(f"\\multicolumn{{{span}}}{{c}}{{{latex_escape(name)}}}")
                rules.append(f"\\cmidrule(lr){{{start}-{start + span - 1}}}")
            else:
                cells += [""] * span
            start += span
        lines.append(" & ".join(cells) + r" \\")
        lines.append(" ".join(rules))
    lines.append(" & ".join(latex_escape(c) for c in table.columns) + r" \\")
    lines.append(r"\midrule")
    for row in table.rows:
        texts = [(f"\\textbf{{{latex_escape(c.text)}}}" if c.bold else latex_escape(c.text)) for c in row]
        lines.append(" & ".join(texts) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if table.notes:
        lines.append(r"\par\footnotesize " + " ".join(latex_escape(n) for n in table.notes))
    lines += [r"\end{table}", ""]
    return "\n".join(lines)


def to_csv_frame(table: Table) -> pd.DataFrame:
    """The table's display text as a DataFrame (column names with their group)."""
    groups = table._column_groups()
    cols = [(f"{g} · {c}" if g else c) for g, c in zip(groups, table.columns)]
    return pd.DataFrame([[c.text for c in r] for r in table.rows], columns=cols)


__all__ = [
    "Cell",
    "Table",
    "table1",
    "table2",
    "table3",
    "stats_table",
    "to_markdown",
    "to_latex",
    "latex_escape",
    "fmt",
    "fmt_p",
    "bold_best",
]
