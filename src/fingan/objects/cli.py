"""`python -m fingan.objects`: load a dataset, print the object table, write manifest.csv."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig

from fingan.runtime import output_dir, seed_everything, write_run_record

from .datasets import load_dataset
from .sdf import sign_check

log = logging.getLogger(__name__)

COLUMNS = [
    "name",
    "status",
    "extent_x",
    "extent_y",
    "extent_z",
    "faces_in",
    "faces",
    "watertight_before",
    "watertight_after",
    "repair_method",
    "units",
    "volume_cm3",
    "max_radius",
    "sdf_shape",
    "sdf_cache",
    "sign_near_nodes",
    "sign_flips",
    "sign_uncertain",
    "load_s",
    "reason",
    "path",
]


def _row(entry, obj, reason: str | None, load_s: float | None, check_sign: bool) -> dict[str, Any]:
    row: dict[str, Any] = {c: None for c in COLUMNS}
    row.update(name=entry.name, path=entry.path, load_s=load_s)
    if obj is None:
        row.update(status="skipped", reason=reason)
        return row
    info = obj.info
    ex = obj.extents
    row.update(
        status="ok",
        extent_x=round(float(ex[0]), 4),
        extent_y=round(float(ex[1]), 4),
        extent_z=round(float(ex[2]), 4),
        faces_in=info["faces_in"],
        faces=info["faces"],
        watertight_before=info["watertight_before"],
        watertight_after=info["watertight_after"],
        repair_method=info["repair_method"],
        units=info["units"],
        volume_cm3=round(obj.volume * 1e6, 2),
        max_radius=round(obj.max_radius, 4),
        sdf_shape="x".join(map(str, info["sdf_shape"])),
        sdf_cache=info["sdf_cache"],
        reason="; ".join(info.get("warnings", [])) or None,
    )
    if check_sign:  # the grid's signs against the exact winding number, nodes within 3 mm
        check = sign_check(obj.sdf, obj.mesh.vertices, obj.mesh.faces, within=0.003)
        row.update(
            sign_near_nodes=check["near_nodes"],
            sign_flips=check["sign_flips"],
            sign_uncertain=check["sign_uncertain"],
        )
    return row


def run_objects(cfg: DictConfig) -> dict[str, Any]:
    """Load `cfg.dataset` (split `cfg.split`, names `cfg.names`), write manifest.csv + run.json.

    Returns {"manifest": path, "rows": list of dicts, "n_ok", "n_skipped", "out_dir"}.
    """
    seed_everything(int(cfg.get("seed", 0)))
    out = output_dir(cfg)
    names = list(cfg.names) if cfg.get("names") else None
    start = time.perf_counter()
    objset = load_dataset(
        cfg.dataset, split=cfg.get("split"), names=names, lazy=True, progress=bool(cfg.get("progress", True))
    )
    objset.load_all()
    rows = []
    for n, p, why in objset.skipped:  # discovery-time skips (folders without a mesh)
        if n not in objset.names:
            rows.append(
                {**{c: None for c in COLUMNS}, "name": n, "path": p, "status": "skipped", "reason": why}
            )
    for i, e in enumerate(objset.entries):
        obj = objset._loaded.get(i)
        rows.append(
            _row(
                e,
                obj,
                objset._failed.get(i),
                objset.load_times.get(e.name),
                bool(cfg.get("sign_check", True)),
            )
        )
    rows.sort(key=lambda r: r["name"])
    df = pd.DataFrame(rows, columns=COLUMNS)
    manifest = Path(out) / "manifest.csv"
    df.to_csv(manifest, index=False)
    n_ok = int((df.status == "ok").sum())
    n_skip = int((df.status != "ok").sum())
    show = df[
        [
            "name",
            "extent_x",
            "extent_y",
            "extent_z",
            "faces",
            "watertight_before",
            "watertight_after",
            "repair_method",
            "sign_flips",
            "sign_uncertain",
            "status",
        ]
    ].copy()
    show["status"] = [s if s == "ok" else f"skipped: {r}" for s, r in zip(df.status, df.reason)]
    with pd.option_context("display.max_rows", None, "display.width", 200, "display.max_colwidth", 80):
        print(show.to_string(index=False))
    print(
        f"\n{cfg.dataset.name}: {n_ok} objects ok, {n_skip} skipped "
        f"({time.perf_counter() - start:.1f} s); manifest: {manifest}"
    )
    write_run_record(
        cfg, Path(out), {"n_ok": n_ok, "n_skipped": n_skip, "time_s": time.perf_counter() - start}
    )
    return {"manifest": manifest, "rows": rows, "n_ok": n_ok, "n_skipped": n_skip, "out_dir": out}
