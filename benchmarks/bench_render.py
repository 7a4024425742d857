"""Rendering speed: 100 RGB-D views (256x256, TinyRenderer) of a ~16k-face object.

    python -m benchmarks.bench_render        # prints a table, writes benchmarks/results/render.json

Uses the shared YCB cracker box (16384 faces, textured) when ../shared is present, and always a
generated 20480-face icosphere, so the numbers exist on any machine.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import trimesh

from fingan.paths import shared_dir
from fingan.render import Renderer, depth_to_points
from fingan.runtime import atomic_write_text

N_VIEWS = 100
RESULTS = Path(__file__).resolve().parent / "results" / "render.json"


def _time(fn, repeats: int = 2) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> list[dict]:
    cases: list[tuple[str, object]] = [("icosphere (generated)", trimesh.creation.icosphere(5, radius=0.06))]
    ycb = shared_dir() / "datasets" / "ycb" / "003_cracker_box" / "google_16k" / "textured.obj"
    if ycb.is_file():
        cases.append(("ycb cracker box (OBJ path)", ycb))
        cases.append(("ycb cracker box (trimesh, textured)", trimesh.load(ycb, force="mesh")))
    rows = []
    with Renderer(256, 256) as r:
        for name, obj in cases:
            seconds, views = _time(lambda: r.render_views(obj, N_VIEWS, seed=0))
            t_pts, pts = _time(
                lambda: depth_to_points(views.depth, views.mask, views.K, views.T_world_camera)
            )
            faces = (
                len(obj.faces)
                if isinstance(obj, trimesh.Trimesh)
                else len(trimesh.load(obj, force="mesh").faces)
            )
            rows.append(
                dict(
                    case=name,
                    faces=faces,
                    views=N_VIEWS,
                    size="256x256",
                    textured=views.textured,
                    seconds=round(seconds, 3),
                    ms_per_view=round(1000 * seconds / N_VIEWS, 2),
                    mask_fraction=round(float(views.mask.mean()), 3),
                    backproject_s=round(t_pts, 4),
                    points=len(pts),
                )
            )
    print(
        f"{'case':38s} {'faces':>6s} {'views':>5s} {'total s':>8s} {'ms/view':>8s} {'mask':>6s} {'backproj s':>10s}"
    )
    for row in rows:
        print(
            f"{row['case']:38s} {row['faces']:6d} {row['views']:5d} {row['seconds']:8.3f} "
            f"{row['ms_per_view']:8.2f} {row['mask_fraction']:6.3f} {row['backproject_s']:10.4f}"
        )
    atomic_write_text(
        RESULTS,
        json.dumps(
            dict(benchmark="render", machine=platform.processor() or platform.machine(), rows=rows), indent=2
        ),
    )
    return rows


if __name__ == "__main__":
    main()
