"""Dataset generation (`python -m fingan.generate`): objects -> renders -> class-seeded planner
grasps -> labels -> one cached dataset in the format of docs/conventions.md ("Generated dataset").

Cache folder ``<generate.cache_dir or fingan.paths.cache_dir()/datasets>/<dataset>-<hash>/`` where
the hash (`generation_hash`) covers every config that changes the content (dataset selection,
hand, grasp analysis, baseline budget, labels, render settings, seed and the content keys of
`generate`) and the hand description's content (`fingan.hand.hand_description_sha256`: its URDF
and mesh files), never the parallelism or progress settings; a changed config gives a new folder.

Resuming: an object whose manifest entry is ``done``, whose npz still has the recorded sha256 and
whose source files (`object_source_sha256`: the mesh file, a URDF and its mesh, an OBJ's
materials and textures) and hand description still hash to the recorded ``source_sha256`` and
``hand_sha256`` is reused; anything else (missing or corrupt npz, changed mesh, ``failed``
entry) is rebuilt, with a warning saying why when it was done.  ``skipped`` objects (unusable
meshes) stay skipped until their source files change.  The manifest is rewritten atomically
after every object, the npz files are written atomically (tmp file + rename); temporaries a
killed run left behind are removed at start.  Objects run in parallel with joblib
(``generate.n_jobs``; the workers stop when their parent dies); a failing object is recorded
(status failed + reason) and the others go on.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import os
import shlex
import time
import traceback
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from joblib import Parallel, delayed, parallel_config
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from ..checks import check_config
from ..hand import hand_description_sha256, load_hand
from ..objects import ObjectLoadError, load_dataset
from ..objects.core import read_urdf_mesh
from ..objects.mesh import DEFAULT_EXTENT_RANGE
from ..paths import cache_dir, resolve
from ..render import Renderer
from ..schemas import GenerateConfig, settings
from ..runtime import (
    atomic_path,
    atomic_write_text,
    exit_with_parent,
    file_sha256,
    git_revision,
    output_dir,
    remove_stale_temporaries,
    seed_everything,
    write_run_record,
)
from .classes import GRASP_CLASSES, NUM_CLASSES
from .labelling import class_joint_means, label_object

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
# `generate` keys that do not change the content (parallelism, progress, where the cache lives).
NON_CONTENT_GENERATE_KEYS = ("n_jobs", "progress", "cache_dir", "verbose", "shard")
NON_CONTENT_DATASET_KEYS = ("n_jobs", "cache", "cache_dir")
HASHED_GROUPS = ("dataset", "hand", "grasp", "baseline", "labels", "render", "generate")


# --------------------------------------------------------------------------- config and paths


def content_config(cfg: DictConfig) -> dict[str, Any]:
    """The part of the composed config that determines the dataset's content (see module doc)."""
    data = OmegaConf.to_container(cfg, resolve=True)
    out = {k: data.get(k) for k in HASHED_GROUPS}
    out["seed"] = data.get("seed")
    out["generate"] = {k: v for k, v in (out["generate"] or {}).items() if k not in NON_CONTENT_GENERATE_KEYS}
    out["dataset"] = {k: v for k, v in (out["dataset"] or {}).items() if k not in NON_CONTENT_DATASET_KEYS}
    # The plausible-extent keys came after datasets were generated; at their defaults they select the
    # same objects as before they existed, so they leave the hash (and the existing caches) as it was.
    for key, default in zip(("min_extent", "max_extent"), DEFAULT_EXTENT_RANGE):
        if key in out["dataset"] and float(out["dataset"][key]) == default:
            del out["dataset"][key]
    # So did generate.palm: at "keep" the candidates are scored where the planner left them, as before.
    if out["generate"].get("palm", "keep") == "keep":
        out["generate"].pop("palm", None)
        out["generate"].pop("approach_travel", None)
    out["format_version"] = FORMAT_VERSION
    out["hand_sha256"] = hand_description_sha256(cfg.hand)
    return out


def generation_hash(cfg: DictConfig) -> str:
    """16 hex digits of sha256 over `content_config(cfg)` (sorted-key JSON)."""
    blob = json.dumps(content_config(cfg), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def cache_root(cfg: DictConfig) -> Path:
    d = settings(GenerateConfig, cfg.generate).cache_dir
    if d is None:
        return cache_dir() / "datasets"
    return resolve(d, must_exist=False)


def dataset_folder(cfg: DictConfig) -> Path:
    """The cache folder of this generation config: ``<cache root>/<dataset name>-<hash>``."""
    return cache_root(cfg) / f"{cfg.dataset.name}-{generation_hash(cfg)}"


def object_source_files(entry) -> list[Path]:
    """The files an object (an `ObjectEntry`) is built from: its mesh file, or a URDF and the mesh
    it names, plus an OBJ's material libraries and their texture images (the renders use them);
    none for procedural objects. Raises ObjectLoadError / OSError for an unreadable URDF."""
    if entry.spec is not None:
        return []
    path = Path(str(entry.path))
    files = [path]
    if path.suffix.lower() == ".urdf":
        path = read_urdf_mesh(path)[0]
        files.append(path)
    if path.suffix.lower() == ".obj" and path.is_file():
        with open(path, "rb") as fh:
            libs = [
                line.split(None, 1)[1].strip().decode(errors="replace")
                for line in fh
                if line.startswith(b"mtllib") and len(line.split(None, 1)) == 2
            ]
        for lib in libs:
            mtl = path.parent / lib
            if not mtl.is_file():
                continue
            files.append(mtl)
            for line in mtl.read_text(errors="replace").splitlines():
                words = line.split()
                if words and words[0].startswith("map_") and (mtl.parent / words[-1]).is_file():
                    files.append(mtl.parent / words[-1])
    return files


def object_source_sha256(entry) -> str | None:
    """Hex sha256 over an object's source files (`object_source_files`: names and bytes), or of
    its procedural spec; None when they cannot be read (the build then fails or skips it)."""
    h = hashlib.sha256()
    try:
        if entry.spec is not None:
            h.update(json.dumps(entry.spec.describe(), sort_keys=True, default=str).encode())
        for f in object_source_files(entry):
            h.update(f.name.encode() + b"\0")
            h.update(file_sha256(f).encode())
    except Exception:  # noqa: BLE001 - unreadable: never reuse, let the build report why
        return None
    return h.hexdigest()


def entry_is_valid(folder: Path, entry: dict | None) -> bool:
    """True when a manifest entry is ``done`` and its npz exists with the recorded checksum."""
    if not entry or entry.get("status") != "done" or not entry.get("file") or not entry.get("sha256"):
        return False
    path = Path(folder) / entry["file"]
    return path.is_file() and file_sha256(path) == entry["sha256"]


def entry_problem(
    folder: Path, entry: dict | None, source_sha256: str | None, hand_sha256: str
) -> str | None:
    """Why a manifest entry cannot be reused (a phrase), or None when it is ``done``, its npz has
    the recorded sha256 and its source files and hand description are the ones it was built from."""
    if not entry:
        return "not built yet"
    if entry.get("status") != "done":
        return f"status {entry.get('status')}"
    if not entry.get("file") or not entry.get("sha256"):
        return "the manifest records no file or checksum for it"
    path = Path(folder) / entry["file"]
    if not path.is_file():
        return f"{path} is missing"
    if file_sha256(path) != entry["sha256"]:
        return f"{path} does not match the sha256 in the manifest"
    if "source_sha256" not in entry:
        return "the manifest records no checksum of its mesh (built by an older fingan)"
    if source_sha256 is None or entry["source_sha256"] != source_sha256:
        return "its mesh (source files) changed since it was built"
    if entry.get("hand_sha256") != hand_sha256:
        return "the hand description changed since it was built"
    return None


def rebuild_advice(root: Path, manifest: dict) -> str:
    """How to rebuild the missing or broken objects of a generated dataset (a clause)."""
    if manifest.get("command"):
        return (
            f"rebuild it with `{manifest['command']}`, which regenerates only the missing or broken objects"
        )
    name = (
        manifest.get("dataset")
        or ((manifest.get("config") or {}).get("dataset") or {}).get("name")
        or "<name>"
    )
    return (
        f"rebuild it with `python -m fingan.generate dataset={name} ...` and the config recorded in "
        f"{Path(root) / 'manifest.json'}, which regenerates only the missing or broken objects"
    )


def verify_objects(root: Path, manifest: dict, names: list[str], objset=None) -> None:
    """Check the npz of every object in `names` against the sha256 its manifest records, and its
    source files against the recorded ``source_sha256`` when there is one; raises ValueError naming
    the file and the command that rebuilds it. `objset`: the ObjectSet of `names` when loaded."""
    root = Path(root)
    entries = manifest.get("objects", {})
    fix = rebuild_advice(root, manifest)
    for n in names:
        e = entries.get(n) or {}
        path = root / str(e.get("file") or f"objects/{n}.npz")
        if not e.get("sha256"):
            raise ValueError(
                f"{root}/manifest.json records no sha256 for object {n} ({path}), so its data cannot "
                f"be verified: {fix}"
            )
        if not path.is_file():
            raise ValueError(
                f"{path} is missing (object {n} is listed as done in {root}/manifest.json): {fix}"
            )
        if file_sha256(path) != e["sha256"]:
            raise ValueError(
                f"{path} does not match the sha256 recorded in {root}/manifest.json (changed or damaged "
                f"after it was generated): {fix}"
            )
    recorded = {n: entries[n]["source_sha256"] for n in names if (entries.get(n) or {}).get("source_sha256")}
    ds_cfg = (manifest.get("config") or {}).get("dataset")
    if recorded and (ds_cfg or objset is not None):
        objset = objset if objset is not None else load_dataset(ds_cfg, names=sorted(recorded))
        for entry in objset.entries:
            if entry.name in recorded and object_source_sha256(entry) != recorded[entry.name]:
                raise ValueError(
                    f"the mesh of object {entry.name} ({entry.path}) changed after {root} was generated "
                    f"from it: {fix}"
                )


def read_manifest(folder: Path) -> dict | None:
    path = Path(folder) / "manifest.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, OSError):
        log.warning("unreadable manifest %s: starting a new one", path)
        return None


def write_manifest(folder: Path, manifest: dict) -> None:
    atomic_write_text(
        Path(folder) / "manifest.json", json.dumps(manifest, indent=1, sort_keys=False, default=str)
    )


@contextlib.contextmanager
def manifest_lock(folder: Path):
    """An exclusive lock (flock on `manifest.lock`) around a read-modify-write of the manifest, so
    shards of one dataset running at once (`generate.shard`) never drop each other's entries."""
    with open(Path(folder) / "manifest.lock", "a") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def commit_manifest(folder: Path, manifest: dict, names: list[str]) -> dict:
    """Write this run's `manifest` with the object entries `names` it set, merged into what is on disk
    (other shards' entries kept), under `manifest_lock`; returns the merged manifest."""
    with manifest_lock(folder):
        disk = read_manifest(folder)
        merged = dict(manifest)
        if disk is not None and disk.get("config_hash") == manifest.get("config_hash"):
            objects = dict(disk.get("objects", {}))
            objects.update({n: manifest["objects"][n] for n in names if n in manifest["objects"]})
            merged["objects"] = objects
        write_manifest(folder, merged)
    manifest["objects"] = merged["objects"]
    return merged


def parse_shard(shard: str | None) -> tuple[int, int] | None:
    """`generate.shard` "i/n" (0 <= i < n) -> (i, n); None -> None (every object)."""
    if shard is None:
        return None
    try:
        i, n = (int(x) for x in str(shard).split("/"))
    except ValueError:
        raise ValueError(f"generate.shard={shard!r}: write it as i/n, e.g. generate.shard=0/4") from None
    if n < 1 or not 0 <= i < n:
        raise ValueError(f"generate.shard={shard!r}: need 0 <= i < n")
    return i, n


# --------------------------------------------------------------------------- one object

_WORKER: dict[str, Any] = {}


def _hand(cfg: DictConfig):
    key = json.dumps(OmegaConf.to_container(cfg.hand, resolve=True), sort_keys=True)
    if _WORKER.get("hand_key") != key:
        _WORKER["hand"], _WORKER["hand_key"] = load_hand(cfg.hand), key
    return _WORKER["hand"]


def _view_seed(seed: int, name: str) -> int:
    return (int(seed) * 1_000_003 + zlib.crc32(name.encode())) % (2**31)


def render_object(obj, cfg_render: DictConfig, seed: int):
    """`RenderSet` of `obj` (render.n_views views): the source OBJ with its texture when there is
    one (scaled to metres), else the watertight mesh; world frame = object frame."""
    path = Path(str(obj.path)) if obj.path else None
    source, scale = obj.mesh, 1.0
    if path is not None and path.suffix.lower() == ".obj" and path.is_file():
        source, scale = str(path), float(obj.info.get("unit_factor", 1.0))
    with Renderer.from_config(cfg_render) as r:
        return r.render_views(source, int(cfg_render.n_views), seed=seed, scale=scale)


def _label(hand, obj, cfg: DictConfig):
    """Class-seeded planner grasps of `obj` (`fingan.data.labelling.label_object` with cfg.generate)."""
    g = settings(GenerateConfig, cfg.generate)
    return label_object(
        hand,
        obj,
        cfg.baseline,
        cfg.grasp,
        cfg.labels,
        seed=int(cfg.seed),
        classes=g.classes,
        spread=g.spread,
        max_interpenetration_cm3=g.max_interpenetration_cm3,
        min_epsilon=g.min_epsilon,
        max_grasps_per_class=g.max_grasps_per_class,
        jitter=g.jitter,
        eval_batch=g.eval_batch,
        palm=g.palm,
        approach_travel=g.approach_travel,
    )


def object_arrays(obj, views, grasps) -> dict[str, np.ndarray]:
    """The npz arrays of one object (docs/conventions.md), from its RenderSet and LabelledGrasps."""
    return {
        "rgb": np.asarray(views.rgb, dtype=np.uint8),
        "depth": np.asarray(views.depth, dtype=np.float32),
        "mask": np.asarray(views.mask, dtype=bool),
        "K": np.asarray(views.K, dtype=np.float32),
        "T_world_camera": np.asarray(views.T_world_camera, dtype=np.float32),
        "grasp_pose": grasps.pose.numpy().astype(np.float32),
        "grasp_q": grasps.q.numpy().astype(np.float32),
        "grasp_q_open": grasps.q_open.numpy().astype(np.float32),
        "grasp_class": grasps.grasp_class.numpy().astype(np.int64),
        "grasp_epsilon": grasps.epsilon.numpy().astype(np.float32),
        "grasp_interpenetration_cm3": grasps.interpenetration_cm3.numpy().astype(np.float32),
        "grasp_n_contacts": grasps.n_contacts.numpy().astype(np.int64),
        "feasible": grasps.feasible.numpy().astype(bool),
        "center_of_mass": obj.center_of_mass.detach().cpu().numpy().astype(np.float32),
        "max_radius": np.asarray(obj.max_radius, dtype=np.float32),
        "extents": np.asarray(obj.extents, dtype=np.float32),
    }


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> str:
    """Write `arrays` compressed to `path` atomically; returns the file's sha256."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:  # a file object: numpy would append ".npz" to a tmp name
            np.savez_compressed(f, **arrays)
    return file_sha256(path)


def generate_object(cfg_data: dict, name: str, split: str, folder: str) -> dict[str, Any]:
    """Build one object's npz (worker entry point; `cfg_data` is the plain composed config).

    Returns its manifest entry (status done / skipped (unusable object) / failed + reason)."""
    torch.set_num_threads(1)  # small tensor ops: extra threads on a busy CPU cost ~1000x
    os.environ.setdefault("FINGAN_SDF_COMPILE", "0")
    cfg = OmegaConf.create(cfg_data)
    start = time.perf_counter()
    entry: dict[str, Any] = {
        "status": "failed",
        "reason": None,
        "split": split,
        "file": None,
        "sha256": None,
        "n_views": 0,
        "n_grasps": 0,
        "class_counts": {c: 0 for c in GRASP_CLASSES},
        "feasible": [False] * NUM_CLASSES,
        "seconds": 0.0,
    }
    timing: dict[str, float] = {}
    try:
        try:
            t = time.perf_counter()
            objs = load_dataset(cfg.dataset, names=[name])
            obj = objs.load(0)
            timing["load_s"] = time.perf_counter() - t
        except (ObjectLoadError, IndexError, KeyError) as exc:
            entry.update(status="skipped", reason=f"unusable object: {exc}")
            return entry
        hand = _hand(cfg)
        t = time.perf_counter()
        views = render_object(obj, cfg.render, _view_seed(int(cfg.seed), name))
        timing["render_s"] = time.perf_counter() - t
        t = time.perf_counter()
        grasps = _label(hand, obj, cfg)
        timing["label_s"] = time.perf_counter() - t
        t = time.perf_counter()
        rel = f"objects/{name}.npz"
        sha = write_npz(Path(folder) / rel, object_arrays(obj, views, grasps))
        timing["write_s"] = time.perf_counter() - t
        entry.update(
            status="done",
            file=rel,
            sha256=sha,
            n_views=int(len(views)),
            n_grasps=int(len(grasps)),
            class_counts=grasps.class_counts(),
            feasible=[bool(x) for x in grasps.feasible.tolist()],
            planner=grasps.stats,
        )
    except Exception as exc:  # noqa: BLE001 - one bad object must not sink the others
        entry.update(status="failed", reason=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
    finally:
        entry["seconds"] = time.perf_counter() - start
        entry["timing"] = timing
    return entry


# --------------------------------------------------------------------------- the whole dataset


def planned_objects(cfg: DictConfig) -> tuple[list[tuple[str, str, Any]], list[tuple[str, str, str]]]:
    """[(name, split, ObjectEntry)] to build and [(name, split, reason)] skipped at discovery, per
    `generate.splits` and the per-split caps `generate.max_objects` (null: the dataset's)."""
    todo, skipped, seen = [], [], set()
    g = settings(GenerateConfig, cfg.generate)
    caps = g.max_objects or {}
    for split in g.splits:
        dcfg = cfg.dataset.copy()
        cap = caps.get(split, None) if hasattr(caps, "get") else caps
        if cap is not None:
            OmegaConf.update(dcfg, "max_objects", int(cap), force_add=True)
        objs = load_dataset(dcfg, split=str(split))
        for e in objs.entries:
            if e.name not in seen:
                seen.add(e.name)
                todo.append((e.name, str(split), e))
        for n, _p, why in objs.skipped:
            if n not in seen:
                seen.add(n)
                skipped.append((n, str(split), str(why)))
    return todo, skipped


def compute_class_means(folder: Path, manifest: dict, cfg_labels) -> np.ndarray:
    """(7, 7) class mean closed q over the TRAIN split's stored grasps (preshape if none)."""
    qs, cs = [], []
    for e in manifest["objects"].values():
        if e.get("split") == "train" and e.get("n_grasps", 0) > 0 and entry_is_valid(folder, e):
            with np.load(Path(folder) / e["file"]) as z:
                qs.append(z["grasp_q"])
                cs.append(z["grasp_class"])
    return class_joint_means(qs, cs, cfg_labels)


def _bar(iterable, total: int, enabled: bool, desc: str):
    if not enabled:
        return iterable
    return tqdm(iterable, total=total, desc=desc, unit="obj")


def run_generate(cfg: DictConfig) -> dict[str, Any]:
    """Generate (or resume) the dataset of `cfg`; returns a summary with `folder` and counts."""
    check_config(cfg, "baseline")  # class-seeded planner runs
    seed_everything(int(cfg.seed))
    t_start = time.perf_counter()
    h = generation_hash(cfg)
    folder = cache_root(cfg) / f"{cfg.dataset.name}-{h}"
    (folder / "objects").mkdir(parents=True, exist_ok=True)
    for d in (folder, folder / "objects"):  # a killed run's half-written files
        remove_stale_temporaries(d)
    hand_sha = hand_description_sha256(cfg.hand)
    manifest = read_manifest(folder)
    if manifest is not None and manifest.get("config_hash") != h:
        raise RuntimeError(
            f"{folder}/manifest.json has config hash {manifest.get('config_hash')} but this "
            f"config hashes to {h}; remove the folder (it does not belong to this config)"
        )
    g = settings(GenerateConfig, cfg.generate)
    val_views = g.val_views
    if val_views >= int(cfg.render.n_views):
        raise ValueError(
            f"generate.val_views={val_views} must be below render.n_views={cfg.render.n_views} "
            f"(the last val_views views of every object are held out)"
        )
    cfg_data = OmegaConf.to_container(cfg, resolve=True)
    manifest = manifest or {"format_version": FORMAT_VERSION, "config_hash": h}
    manifest.update(
        format_version=FORMAT_VERSION,
        config_hash=h,
        config=cfg_data,
        classes=list(GRASP_CLASSES),
        val_views=val_views,
        dataset=str(cfg.dataset.name),
        git_revision=git_revision(),
    )
    command = _command_line()
    if command:
        manifest["command"] = command
    manifest.setdefault("objects", {})
    todo, skipped = planned_objects(cfg)
    shard = parse_shard(g.shard)
    if shard is not None:  # every n-th planned object from the i-th: stable, whatever is already done
        todo = todo[shard[0] :: shard[1]]  # (the skipped ones every shard records alike)
    for name, split, why in skipped:
        manifest["objects"][name] = {
            "status": "skipped",
            "reason": why,
            "split": split,
            "file": None,
            "sha256": None,
            "n_views": 0,
            "n_grasps": 0,
            "class_counts": {c: 0 for c in GRASP_CLASSES},
            "feasible": [False] * NUM_CLASSES,
            "seconds": 0.0,
        }
    build, reused, sources = [], 0, {}
    for name, split, obj_entry in todo:
        e = manifest["objects"].get(name)
        sources[name] = src = object_source_sha256(obj_entry)
        if e and e.get("status") == "skipped" and src is not None and e.get("source_sha256") == src:
            continue  # unusable mesh, unchanged
        why = entry_problem(folder, e, src, hand_sha)
        if why is None:
            reused += 1
            continue
        if e and e.get("status") == "done":
            log.warning("object %s: %s; rebuilding it", name, why)
        build.append((name, split))
    mine = [n for n, _s, _w in skipped] + [n for n, _s, _e in todo]
    manifest = commit_manifest(folder, manifest, mine)
    if "class_joint_means" not in manifest:
        manifest["class_joint_means"] = compute_class_means(folder, manifest, cfg.labels).tolist()
        manifest = commit_manifest(folder, manifest, mine)
    n_jobs = g.n_jobs or 1
    progress = g.progress
    log.info(
        "generate %s: %d objects to build, %d reused, %d skipped -> %s",
        cfg.dataset.name,
        len(build),
        reused,
        len(skipped),
        folder,
    )
    if n_jobs == 1 or len(build) <= 1:
        results = (generate_object(cfg_data, n, s, str(folder)) for n, s in build)
    else:
        results = parallel_unordered(_named, [(cfg_data, n, s, str(folder)) for n, s in build], n_jobs)
    built = []
    for res in _bar(results, len(build), progress, f"generate[{cfg.dataset.name}]"):
        name, entry = res if isinstance(res, tuple) else (build[len(built)][0], res)
        entry.update(source_sha256=sources.get(name), hand_sha256=hand_sha)
        manifest["objects"][name] = entry
        built.append(name)
        if entry["status"] != "done":
            log.warning("object %s: %s (%s)", name, entry["status"], entry.get("reason"))
        manifest = commit_manifest(folder, manifest, [name])
    # the class means over every shard's objects done so far (the last shard to end sees them all)
    with manifest_lock(folder):
        merged = read_manifest(folder) or manifest
        merged["class_joint_means"] = compute_class_means(folder, merged, cfg.labels).tolist()
        write_manifest(folder, merged)
    manifest = merged
    summary = summarize_manifest(manifest)
    summary.update(folder=str(folder), built=built, reused=reused, seconds=time.perf_counter() - t_start)
    out = output_dir(cfg)
    write_run_record(cfg, out, {k: v for k, v in summary.items() if k != "built"})
    print(format_summary(summary))
    return summary


def _named(cfg_data, name, split, folder):
    return name, generate_object(cfg_data, name, split, folder)


def _command_line() -> str | None:
    """`python -m fingan.generate <this run's overrides>` under Hydra (None in process)."""
    try:
        if HydraConfig.initialized():
            task = [
                o for o in HydraConfig.get().overrides.task if not o.split("=", 1)[0].startswith("hydra.")
            ]
            return shlex.join(["python", "-m", "fingan.generate", *task])
    except Exception:  # noqa: BLE001 - a convenience for error messages only
        pass
    return None


def parallel_unordered(fn, arg_tuples: list[tuple], n_jobs: int):
    """`fn(*args)` for every args tuple on `n_jobs` joblib (loky) worker processes that stop with
    this process (`fingan.runtime.exit_with_parent`); yields the results as they finish."""
    with parallel_config(backend="loky", initializer=exit_with_parent, initargs=(os.getpid(),)):
        return Parallel(n_jobs=n_jobs, return_as="generator_unordered")(delayed(fn)(*a) for a in arg_tuples)


def summarize_manifest(manifest: dict) -> dict[str, Any]:
    """Counts over a manifest: objects per status and split, grasps, per-class grasp and
    feasible-object counts, mean seconds per built object."""
    objs = manifest["objects"]
    status = {s: sum(e["status"] == s for e in objs.values()) for s in ("done", "skipped", "failed")}
    done = [e for e in objs.values() if e["status"] == "done"]
    per_split = {}
    for e in done:
        per_split[e["split"]] = per_split.get(e["split"], 0) + 1
    return {
        "objects": status,
        "done_per_split": per_split,
        "n_grasps": int(sum(e["n_grasps"] for e in done)),
        "n_views": int(sum(e["n_views"] for e in done)),
        "class_grasps": {c: int(sum(e["class_counts"].get(c, 0) for e in done)) for c in GRASP_CLASSES},
        "class_objects": {
            c: int(sum(bool(e["feasible"][i]) for e in done)) for i, c in enumerate(GRASP_CLASSES)
        },
        "objects_without_grasps": sorted(
            n for n, e in objs.items() if e["status"] == "done" and e["n_grasps"] == 0
        ),
        "failed": {n: e.get("reason") for n, e in objs.items() if e["status"] == "failed"},
        "skipped": {n: e.get("reason") for n, e in objs.items() if e["status"] == "skipped"},
        "mean_object_seconds": float(np.mean([e["seconds"] for e in done])) if done else float("nan"),
    }


def format_summary(s: dict[str, Any]) -> str:
    lines = [
        f"dataset {s['folder']}: {s['objects']} per split {s['done_per_split']}, "
        f"{s['n_grasps']} grasps, {s['n_views']} views; built {len(s['built'])}, reused {s['reused']}, "
        f"{s['seconds']:.1f} s ({s['mean_object_seconds']:.1f} s per object)",
        f"{'class':18s} {'grasps':>7s} {'objects':>8s}",
    ]
    for c in GRASP_CLASSES:
        lines.append(f"{c:18s} {s['class_grasps'][c]:7d} {s['class_objects'][c]:8d}")
    if s["failed"]:
        lines.append(f"failed: {s['failed']}")
    if s["skipped"]:
        lines.append(f"skipped: {s['skipped']}")
    return "\n".join(lines)
