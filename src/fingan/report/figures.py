"""Figures as PNG, byte-reproducible: Figure 3 histograms and the best-grasp pictures hook.

Drawn with matplotlib's object API on an Agg canvas (no pyplot state, no backend switch), under
matplotlib's default style (a user's matplotlibrc cannot change the bytes), with the PNG
"Software" text chunk removed; Agg PNGs carry no timestamp otherwise.
"""

from __future__ import annotations

import importlib
import json
import logging
from pathlib import Path
from typing import Callable

import matplotlib
import matplotlib.style
import numpy as np
import pandas as pd
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..geometry import pose_matrix
from ..hand import load_hand
from ..objects import load_dataset
from .tables import label_name, method_name, order_labels, order_methods

log = logging.getLogger(__name__)

PNG_METADATA = {"Software": None}
DPI = 100
COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]

# Draws one grasp on a matplotlib 3-D Axes: draw(ax, grasp_row) with the row's dataset, split,
# object, pose_t (3,), pose_r (3,) axis-angle and q (7,), in the object's frame (metres).
GraspDrawer = Callable[[object, pd.Series], None]


def file_label(label: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in label)


def save_png(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI, metadata=PNG_METADATA)
    return path


def _bins(values: list[np.ndarray], n: int = 20) -> np.ndarray:
    allv = np.concatenate([v for v in values if v.size] or [np.zeros(1)])
    lo, hi = float(np.min(allv)), float(np.max(allv))
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    return np.linspace(lo, hi, n + 1)


def figure3(
    top: pd.DataFrame,
    out_dir: Path,
    *,
    baseline: str,
    treatment: str,
    top_k: int,
    full_variant: str = "none",
    bins: int = 20,
) -> list[Path]:
    """Per dataset label, `figure3_<label>.png`: histograms of ε and interpenetration (cm³) of the
    top-k grasps per object, one colour per method, shared bin edges per panel. Returns the files."""
    files = []
    full = top[top["variant"] == full_variant]
    for label in order_labels(full["label"]):
        here = full[full["label"] == label]
        methods = order_methods(here["method"], [baseline, treatment])
        with matplotlib.style.context("default"):
            fig = Figure(figsize=(8.0, 3.2), dpi=DPI)
            axes = fig.subplots(1, 2)
            for ax, col, xlabel in (
                (axes[0], "epsilon", "ε-quality (Ferrari–Canny)"),
                (axes[1], "interpenetration_cm3", "interpenetration (cm³)"),
            ):
                vals = [here.loc[here["method"] == m, col].dropna().to_numpy(dtype=float) for m in methods]
                edges = _bins(vals, bins)
                for i, (m, v) in enumerate(zip(methods, vals)):
                    ax.hist(
                        v,
                        bins=edges,
                        alpha=0.5,
                        color=COLORS[i % len(COLORS)],
                        label=f"{method_name(m)} (n={v.size})",
                    )
                ax.set_xlabel(xlabel)
                ax.set_ylabel("grasps")
                ax.legend(fontsize=8)
            fig.suptitle(f"{label_name(label)}: top-{top_k} grasps per object")
            fig.tight_layout()
            files.append(save_png(fig, out_dir / f"figure3_{file_label(label)}.png"))
    return files


def find_drawer(run_dirs: dict | None = None) -> GraspDrawer | None:
    """A `draw(ax, row)` for result rows: the hand (from the row's run config) at the row's pose and
    q beside the object (loaded through the run's dataset config), or None when the run folders
    are unknown or the drawing module is missing."""
    try:
        draw = importlib.import_module("fingan.hand.draw")
    except ImportError:
        return None
    if not run_dirs:
        return None
    cache: dict = {}

    def drawer(ax, row) -> None:
        run = str(row["run"])
        if run not in cache:
            cfg = json.loads((Path(run_dirs[run]) / "run.json").read_text())["config"]
            cache[run] = (load_hand(cfg["hand"]), cfg)
        hand, cfg = cache[run]
        key = (run, str(row["object"]))
        if key not in cache:
            objs = load_dataset(cfg["dataset"], names=[str(row["object"])])
            cache[key] = objs.load(0).mesh
        pose = pose_matrix(
            torch.tensor([list(row["pose_t"])], dtype=torch.float32),
            torch.tensor([list(row["pose_r"])], dtype=torch.float32),
        )
        draw.draw_grasp(ax, hand, cache[key], pose, torch.tensor([list(row["q"])], dtype=torch.float32))

    return drawer


def best_grasp_pictures(
    top: pd.DataFrame,
    out_dir: Path,
    *,
    baseline: str,
    treatment: str,
    draw: GraspDrawer | None = None,
    n_objects: int = 3,
    full_variant: str = "none",
    run_dirs: dict | None = None,
) -> tuple[list[Path], str]:
    """Per dataset label, `best_grasps_<label>.png`: the best grasp of each method on the first
    `n_objects` objects (by name) that every method has. `draw(ax, row)` renders one grasp on a 3-D
    Axes; default `fingan.hand.draw.draw_grasp`. Returns (files, note); without a drawer, or when it
    fails, no file is written and the note says why (the report goes on)."""
    draw = draw or find_drawer(run_dirs)
    if draw is None:
        return [], (
            "Pictures of the best grasps skipped: no drawer (the evaluation run folders with their "
            "run.json are needed to load the hand and objects)."
        )
    if n_objects < 1:
        return [], "Pictures of the best grasps skipped: report.n_picture_objects < 1."
    full = top[(top["variant"] == full_variant) & (top["topk_rank"] == 0)]
    files = []
    for label in order_labels(full["label"]):
        here = full[full["label"] == label]
        methods = order_methods(here["method"], [baseline, treatment])
        common = sorted(set.intersection(*(set(here.loc[here["method"] == m, "object"]) for m in methods)))
        objects = common[:n_objects]
        if not objects:
            continue
        with matplotlib.style.context("default"):
            fig = Figure(figsize=(3.0 * len(methods), 3.0 * len(objects)), dpi=DPI)
            for i, obj in enumerate(objects):
                for j, m in enumerate(methods):
                    rows = here[(here["object"] == obj) & (here["method"] == m)].sort_values(
                        "run", kind="stable"
                    )
                    row = rows.iloc[0]
                    ax = fig.add_subplot(
                        len(objects), len(methods), i * len(methods) + j + 1, projection="3d"
                    )
                    try:
                        draw(ax, row)
                    except Exception as exc:  # a drawing bug must not lose the tables
                        log.warning("best-grasp drawing failed: %s", exc)
                        return (
                            files,
                            f"Pictures of the best grasps skipped: the drawer failed ({type(exc).__name__}: {exc}).",
                        )
                    ax.set_title(f"{obj}\n{method_name(m)}, ε = {row['epsilon']:.3f}", fontsize=8)
            fig.tight_layout()
            files.append(save_png(fig, out_dir / f"best_grasps_{file_label(label)}.png"))
    return files, ""


def figure1(
    rows: pd.DataFrame,
    views: dict[str, dict],
    hand,
    *,
    shape: str = "cnn",
    method: str = "multifingan",
) -> Figure | None:
    """The paper's Figure 1 for the pick test: per object of `views` (name -> {rgb (H, W, 3) uint8,
    mask (H, W) bool, vertices (V, 3), faces (F, 3): the `shape` completed mesh, world frame}), the
    input image with the segmented outline, the completed shape, and the grasp `method` chose on it
    (its `rows` entry: pose_t, pose_r, q in the world frame) with the pick's outcome. None when no
    object has a row of that shape and method."""
    draw = importlib.import_module("fingan.hand.draw")
    pick = rows[(rows["shape"] == shape) & (rows["method"] == method)]
    names = [n for n in views if n in set(pick["object"])]
    if not names:
        return None
    with matplotlib.style.context("default"):
        fig = Figure(figsize=(9.0, 3.0 * len(names)), dpi=DPI)
        for i, name in enumerate(names):
            v = views[name]
            row = pick[pick["object"] == name].iloc[0]
            ax = fig.add_subplot(len(names), 3, 3 * i + 1)
            ax.imshow(v["rgb"])
            ax.contour(v["mask"].astype(float), levels=[0.5], colors=["#d62728"], linewidths=0.8)
            ys, xs = np.nonzero(v["mask"])
            if len(xs):
                pad = 0.6 * max(xs.max() - xs.min(), ys.max() - ys.min()) + 10
                ax.set_xlim(xs.mean() - pad, xs.mean() + pad)
                ax.set_ylim(ys.mean() + pad, ys.mean() - pad)
            ax.set_axis_off()
            ax.set_title(f"{name}: input view, segmented", fontsize=8)
            mesh = _Mesh(np.asarray(v["vertices"]), np.asarray(v["faces"]))
            ax = fig.add_subplot(len(names), 3, 3 * i + 2, projection="3d")
            draw.draw_mesh(ax, mesh)
            draw.set_equal_axes(ax, mesh.vertices)
            ax.set_title(f"completed ({shape})", fontsize=8)
            ax.tick_params(labelsize=5)
            ax = fig.add_subplot(len(names), 3, 3 * i + 3, projection="3d")
            if row["pose_t"] is None:
                draw.draw_mesh(ax, mesh)
                draw.set_equal_axes(ax, mesh.vertices)
                ax.tick_params(labelsize=5)
                ax.set_title(f"{method_name(method)}: {row['sim_reason']}", fontsize=8)
            else:
                pose = pose_matrix(
                    torch.tensor([list(row["pose_t"])], dtype=torch.float32),
                    torch.tensor([list(row["pose_r"])], dtype=torch.float32),
                )
                draw.draw_grasp(ax, hand, mesh, pose, torch.tensor([list(row["q"])], dtype=torch.float32))
                outcome = "held" if bool(row["sim_success"]) else str(row["sim_reason"])
                ax.set_title(f"{method_name(method)}: ε = {row['epsilon']:.3f}, {outcome}", fontsize=8)
        fig.tight_layout()
    return fig


class _Mesh:
    """The two fields the drawing functions read from a trimesh (vertices, triangles), coarsened for
    drawing: vertices clustered on a `cell` m grid (their mean), faces that collapse dropped; a
    completed surface's 20-40k faces otherwise reach the drawing's face budget as scattered holes."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, cell: float = 0.003):
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        _, cluster = np.unique(np.floor(v / cell).astype(np.int64), axis=0, return_inverse=True)
        cluster = cluster.reshape(-1)
        counts = np.bincount(cluster)
        merged = np.stack([np.bincount(cluster, weights=v[:, k]) / counts for k in range(3)], axis=1)
        g = cluster[f]
        keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])
        self.vertices, self.faces = merged, g[keep]
        self.triangles = merged[self.faces]
