"""Datasets of objects (`dataset=` config group): discovery, splits, lazy loading, skipping.

Loaders (`dataset.loader`):
- `ycb`: `<root>/<id>_<name>/google_16k/textured.obj` (or `nontextured.{obj,ply,stl}`), metres;
- `egad`: `<root>/egad_eval_set/*.obj` (or `<root>/*.obj`), millimetres;
- `random_urdfs`: `<root>/NNN/NNN.urdf` + its mesh, the URDF's mesh scale applied; `root: null`
  means the copy inside the installed pybullet wheel (so a fresh machine has objects);
- `primitives`: the procedural set of `fingan.objects.primitives` (no files).

Splits are config: `dataset.splits.<split>` is a list of fnmatch patterns over object names; a
pattern `!pat` excludes, `@other` includes split `other`, `!@other` excludes it. `max_objects`
caps the chosen split (after sorting by name). Bad objects are skipped with a warning naming
the file and the reason, and recorded in `ObjectSet.skipped`.
"""

from __future__ import annotations

import dataclasses

import fnmatch
import logging
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import pybullet_data
from joblib import Parallel, delayed
from tqdm import tqdm

from fingan.paths import resolve

from .core import DEFAULT_DENSITY, GraspObject, build_object, load_object
from .mesh import DEFAULT_EXTENT_RANGE, ObjectLoadError
from .primitives import primitive_mesh, primitive_specs
from .sdf import SDFSettings
from ..schemas import dataset_settings

log = logging.getLogger(__name__)

LOADERS = ("ycb", "egad", "random_urdfs", "primitives", "union")
YCB_MESHES = ("textured.obj", "nontextured.obj", "nontextured.ply", "nontextured.stl")


@dataclass
class ObjectEntry:
    """A discovered object, not loaded yet: name, dataset, path (file or `primitives://name`)."""

    name: str
    dataset: str
    path: str
    units: str = "auto"
    scale: float = 1.0
    spec: Any = None  # PrimitiveSpec for procedural objects
    opts: Any = None  # LoadOptions of its own (a union's part), else the set's


@dataclass
class LoadOptions:
    """Per-object build settings shared by a dataset (from `cfg.dataset`)."""

    sdf: SDFSettings = field(default_factory=SDFSettings)
    surface_samples: int = 2048
    sample_seed: int = 0
    cache: bool = True
    cache_dir: str | None = None
    remesh_pitch: float = 0.002
    allow_remesh: bool = True
    extent_range: tuple[float, float] = DEFAULT_EXTENT_RANGE  # (dataset.min_extent, dataset.max_extent) m
    masses: dict[str, float] = field(default_factory=dict)  # measured masses (kg) by object name
    density: float = DEFAULT_DENSITY  # kg/m^3 for the others


def load_entry(entry: ObjectEntry, opts: LoadOptions) -> GraspObject:
    """Load one entry; raises ObjectLoadError (file + reason) when it is unusable."""
    kw = dict(
        dataset=entry.dataset,
        units=entry.units,
        scale=entry.scale,
        sdf=opts.sdf,
        surface_samples=opts.surface_samples,
        sample_seed=opts.sample_seed,
        cache=opts.cache,
        cache_dir=opts.cache_dir,
        remesh_pitch=opts.remesh_pitch,
        allow_remesh=opts.allow_remesh,
        extent_range=opts.extent_range,
        mass=opts.masses.get(entry.name),
        density=opts.density,
    )
    if entry.spec is not None:
        mesh = primitive_mesh(entry.spec)
        obj = build_object(mesh.vertices, mesh.faces, name=entry.name, path=entry.path, **kw)
        obj.info["primitive"] = entry.spec.describe()
        return obj
    return load_object(entry.path, name=entry.name, **kw)


def _timed_load(entry: ObjectEntry, opts: LoadOptions) -> tuple[GraspObject | None, str | None, float]:
    """(object, None, seconds) or (None, reason, seconds); never raises (joblib workers)."""
    opts = entry.opts if entry.opts is not None else opts
    start = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            obj = load_entry(entry, opts)
        obj.info["warnings"] = [str(w.message) for w in caught]
        obj.info["load_s"] = time.perf_counter() - start
        return obj, None, time.perf_counter() - start
    except ObjectLoadError as exc:
        return None, str(exc), time.perf_counter() - start
    except Exception as exc:  # anything else about one object must not end the run
        return None, f"{type(exc).__name__}: {exc}", time.perf_counter() - start


class ObjectSet:
    """The objects of one dataset split, loaded lazily.

    entries: discovered ObjectEntry list (name, path); load(i) -> GraspObject (raises
    ObjectLoadError); objects: all loadable objects (loads on first access); iterating yields
    objects one at a time (memory-friendly); skipped: (name, path, reason) for every object that
    was found but is unusable (discovery or load), each also warned about.
    """

    def __init__(
        self,
        dataset: str,
        entries: list[ObjectEntry],
        opts: LoadOptions,
        skipped: list[tuple[str, str, str]] | None = None,
        n_jobs: int = 1,
        progress: bool = False,
    ):
        self.dataset = dataset
        self.entries = entries
        self.opts = opts
        self.skipped: list[tuple[str, str, str]] = list(skipped or [])
        self.n_jobs = int(n_jobs or 1)
        self.progress = progress
        self._loaded: dict[int, GraspObject] = {}
        self._failed: dict[int, str] = {}
        self.load_times: dict[str, float] = {}

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.entries]

    def load(self, i: int) -> GraspObject:
        """The i-th entry's object (cached after the first load)."""
        if i in self._loaded:
            return self._loaded[i]
        if i in self._failed:
            raise ObjectLoadError(self._failed[i])
        obj, reason, dt = _timed_load(self.entries[i], self.opts)
        self._record(i, obj, reason, dt)
        if obj is None:
            raise ObjectLoadError(reason)
        return obj

    def _record(self, i: int, obj: GraspObject | None, reason: str | None, dt: float) -> None:
        e = self.entries[i]
        self.load_times[e.name] = dt
        if obj is not None:
            # Re-emit here, in the parent process (joblib workers' warnings are otherwise lost).
            for msg in obj.info.get("warnings", []):
                warnings.warn(msg)
            self._loaded[i] = obj
            return
        self._failed[i] = str(reason)
        self.skipped.append((e.name, e.path, str(reason)))
        msg = f"skipping object {e.dataset}/{e.name} ({e.path}): {reason}"
        log.warning(msg)
        warnings.warn(msg)

    def load_all(self) -> list[GraspObject]:
        """Load every entry (joblib across `n_jobs` processes when > 1), skipping bad ones."""
        todo = [i for i in range(len(self.entries)) if i not in self._loaded and i not in self._failed]
        if todo and self.n_jobs != 1:
            results = Parallel(n_jobs=self.n_jobs, return_as="generator")(
                delayed(_timed_load)(self.entries[i], self.opts) for i in todo
            )
            for i, res in zip(todo, self._bar(results, len(todo))):
                self._record(i, *res)
        else:
            for i in self._bar(todo, len(todo)):
                self._record(i, *_timed_load(self.entries[i], self.opts))
        return [self._loaded[i] for i in sorted(self._loaded)]

    def _bar(self, it, total):
        if not self.progress:
            return it
        return tqdm(it, total=total, desc=f"objects[{self.dataset}]", unit="obj")

    @property
    def objects(self) -> list[GraspObject]:
        return self.load_all()

    def __iter__(self) -> Iterator[GraspObject]:
        for i in range(len(self.entries)):
            try:
                yield self.load(i)
            except ObjectLoadError:
                continue

    def get(self, name: str) -> GraspObject:
        """The object called `name` (KeyError if not in this set)."""
        for i, e in enumerate(self.entries):
            if e.name == name:
                return self.load(i)
        raise KeyError(f"object {name!r} not in dataset {self.dataset} ({len(self.entries)} entries)")

    def status(self, i: int) -> str:
        """'ok', 'skipped' or 'pending' for entry i."""
        return "ok" if i in self._loaded else "skipped" if i in self._failed else "pending"

    def __repr__(self) -> str:
        return (
            f"ObjectSet({self.dataset}, entries={len(self.entries)}, loaded={len(self._loaded)}, "
            f"skipped={len(self.skipped)})"
        )


# --------------------------------------------------------------------------------------------
# Config handling


def resolve_root(cfg: Any, loader: str) -> Path:
    """`dataset.root` as a Path (`fingan.paths.resolve`: working dir, repository, shared data); clear errors."""
    root = dataset_settings(cfg).root
    if root is None or str(root) == "":
        if loader == "random_urdfs":
            return Path(pybullet_data.getDataPath()) / "random_urdfs"
        hint = {
            "ycb": "the folder holding <id>_<name>/google_16k/textured.obj, "
            "e.g. dataset.root=../shared/datasets/ycb",
            "egad": "the folder holding egad_eval_set/*.obj, e.g. dataset.root=../shared/datasets/egad",
        }
        raise FileNotFoundError(
            f"dataset '{loader}' needs its data folder: set dataset.root=... "
            f"({hint.get(loader, 'the dataset folder')})"
        )
    path = resolve(root, must_exist=False)
    if not path.is_dir():
        raise FileNotFoundError(
            f"dataset.root={root} does not exist (resolved to {path}); "
            f"set dataset.root=... to the {loader} data folder"
        )
    return path


def discover(cfg: Any) -> tuple[list[ObjectEntry], list[tuple[str, str, str]]]:
    """All objects of the dataset config, sorted by name, plus folders without a usable mesh."""
    d = dataset_settings(cfg)
    loader, name, units, scale = d.loader, d.name, d.units, d.scale
    entries: list[ObjectEntry] = []
    bad: list[tuple[str, str, str]] = []
    if loader == "union":
        for part in union_parts(d):
            e, b = discover(part)
            opts = load_options(part)
            entries += [dataclasses.replace(x, opts=opts) for x in e]
            bad += b
        _check_unique(d, [x.name for x in entries] + [b[0] for b in bad])
        return entries, bad
    if loader == "primitives":
        for spec in primitive_specs(d.counts, tuple(d.size_range), d.generator_seed):
            entries.append(ObjectEntry(spec.name, name, f"primitives://{spec.name}", "m", scale, spec))
        return sorted(entries, key=lambda e: e.name), bad
    root = resolve_root(cfg, loader)
    if loader == "ycb":
        for d in sorted(p for p in root.iterdir() if p.is_dir()):
            mesh = next((d / "google_16k" / m for m in YCB_MESHES if (d / "google_16k" / m).is_file()), None)
            if mesh is None:
                bad.append((d.name, str(d), "no google_16k/textured.obj or nontextured.{obj,ply,stl}"))
                continue
            entries.append(ObjectEntry(d.name, name, str(mesh), units, scale))
    elif loader == "egad":
        folder = root / "egad_eval_set" if (root / "egad_eval_set").is_dir() else root
        for f in sorted(folder.glob("*.obj")):
            entries.append(ObjectEntry(f.stem, name, str(f), units, scale))
    elif loader == "random_urdfs":
        for d in sorted(p for p in root.iterdir() if p.is_dir()):
            urdf = d / f"{d.name}.urdf"
            if urdf.is_file():
                entries.append(ObjectEntry(d.name, name, str(urdf), units, scale))
    else:
        raise ValueError(f"dataset.loader={loader!r} is not one of {list(LOADERS)}")
    if not entries:
        raise FileNotFoundError(
            f"dataset '{name}': no objects found under {root} (check dataset.root and the {loader} layout)"
        )
    return entries, bad


def union_parts(d: Any) -> list[Any]:
    """The part configs of a union dataset (`UnionDatasetConfig.parts`), each named after its key."""
    if not d.parts:
        raise ValueError(f"dataset '{d.name}' (loader union) has no parts: set dataset.parts.<name>=<config>")
    out = []
    for key, part in d.parts.items():
        part = dict(part)
        part.setdefault("name", key)
        if part.get("loader") == "union":
            raise ValueError(f"dataset '{d.name}': part {key!r} is a union itself (not supported)")
        out.append(dataset_settings(part))
    return out


def _check_unique(d: Any, names: list[str]) -> None:
    seen, dup = set(), set()
    for n in names:
        (dup if n in seen else seen).add(n)
    if dup:
        raise ValueError(f"dataset '{d.name}': object names {sorted(dup)[:5]} occur in more than one part")


def _matches(name: str, splits: Any, split: str, _seen: tuple[str, ...] = ()) -> bool:
    if split in _seen:
        raise ValueError(f"dataset.splits: circular reference through '@{split}'")
    pats = (splits or {}).get(split)
    if pats is None:
        raise KeyError(f"dataset.splits has no split {split!r} (have: {list(splits or {})})")
    if isinstance(pats, str):
        pats = [pats]
    inc = exc = False
    for p in pats:
        p = str(p)
        neg = p.startswith("!")
        body = p[1:] if neg else p
        hit = (
            _matches(name, splits, body[1:], _seen + (split,))
            if body.startswith("@")
            else fnmatch.fnmatchcase(name, body)
        )
        if hit and neg:
            exc = True
        elif hit:
            inc = True
    return inc and not exc


def select_names(names: list[str], splits: Any, split: str | None) -> list[str]:
    """The names in `split` (all when split is None), order kept. See the module docstring."""
    if split is None:
        return list(names)
    return [n for n in names if _matches(n, splits, split)]


def load_options(cfg: Any) -> LoadOptions:
    d = dataset_settings(cfg)
    cache_dir = None if d.cache_dir is None else str(resolve(d.cache_dir, must_exist=False))
    return LoadOptions(
        sdf=d.sdf,
        surface_samples=d.surface_samples,
        sample_seed=d.sample_seed,
        cache=d.cache,
        cache_dir=cache_dir,
        remesh_pitch=d.remesh_pitch,
        allow_remesh=d.allow_remesh,
        extent_range=extent_range(d),
        masses={str(k): float(v) for k, v in (d.masses or {}).items()},
        density=float(d.density),
    )


def extent_range(cfg: Any) -> tuple[float, float]:
    """(dataset.min_extent, dataset.max_extent) in metres, checked: 0 < min < max."""
    d = dataset_settings(cfg)
    lo, hi = d.min_extent, d.max_extent
    if not 0 < lo < hi:
        raise ValueError(
            f"dataset.min_extent and dataset.max_extent must satisfy 0 < min < max (metres), "
            f"got {lo:g} and {hi:g}"
        )
    return lo, hi


def load_dataset(
    cfg_dataset: Any,
    split: str | None = None,
    names: list[str] | None = None,
    *,
    lazy: bool = True,
    n_jobs: int | None = None,
    progress: bool = False,
) -> ObjectSet:
    """The ObjectSet of `cfg.dataset` (a DictConfig or mapping; see conf/dataset/*.yaml).

    split: a key of `dataset.splits` (e.g. "train", "unseen") or None for all; names: explicit
    names or patterns (override split and `max_objects`). lazy=False loads every object now
    (with `n_jobs` processes, default `dataset.n_jobs`); otherwise objects load on access.
    """
    d = dataset_settings(cfg_dataset)
    if d.loader == "union":
        return _load_union(d, split, names, lazy=lazy, n_jobs=n_jobs, progress=progress)
    entries, bad = discover(d)
    pool = [e.name for e in entries] + [b[0] for b in bad]
    if names is not None:
        pats = [str(n) for n in names]
        keep = {n for n in pool if any(fnmatch.fnmatchcase(n, p) for p in pats)}
        missing = [p for p in pats if not any(fnmatch.fnmatchcase(n, p) for n in pool)]
        if missing:
            raise KeyError(f"dataset '{d.name}': no objects named {missing}")
    else:
        keep = set(select_names(pool, d.splits, split))
        sel = d.select
        if sel is not None:
            sel = [sel] if isinstance(sel, str) else list(sel)
            keep = {n for n in keep if any(fnmatch.fnmatchcase(n, str(p)) for p in sel)}
        cap = d.max_objects
        if cap is not None:
            keep = set(sorted(keep)[: int(cap)])
    entries = [e for e in entries if e.name in keep]
    bad = [b for b in bad if b[0] in keep]
    for n, p, why in bad:
        warnings.warn(f"skipping object {n} ({p}): {why}")
    objset = ObjectSet(
        d.name,
        entries,
        load_options(d),
        skipped=bad,
        n_jobs=int(n_jobs if n_jobs is not None else d.n_jobs),
        progress=progress,
    )
    if not lazy:
        objset.load_all()
    return objset


def _load_union(d: Any, split: str | None, names: list[str] | None, **kw) -> ObjectSet:
    """A union's ObjectSet: each part's selection (its split and max_objects; explicit `names` may come
    from any part), concatenated in `parts` order with each entry's own load options; the union's
    max_objects caps the total."""
    entries: list[ObjectEntry] = []
    bad: list[tuple[str, str, str]] = []
    found: set[str] = set()
    for part in union_parts(d):
        want = None
        if names is not None:
            pool = [e.name for e in discover(part)[0]]
            want = [p for p in map(str, names) if any(fnmatch.fnmatchcase(n, p) for n in pool)]
            found |= set(want)
            if not want:
                continue
        sub = load_dataset(part, split=split, names=want, lazy=True)
        opts = load_options(part)
        entries += [dataclasses.replace(e, opts=opts) for e in sub.entries]
        bad += sub.skipped
    if names is not None:
        missing = [p for p in map(str, names) if p not in found]
        if missing:
            raise KeyError(f"dataset '{d.name}': no objects named {missing}")
    elif d.max_objects is not None:
        entries = entries[: int(d.max_objects)]
    _check_unique(d, [e.name for e in entries])
    objset = ObjectSet(
        d.name,
        entries,
        load_options(d),
        skipped=bad,
        n_jobs=int(kw["n_jobs"] if kw.get("n_jobs") is not None else d.n_jobs),
        progress=kw.get("progress", False),
    )
    if not kw.get("lazy", True):
        objset.load_all()
    return objset
