"""Native kernels (`trilinear.c`) for the hot SDF loops: built on first use, loaded through ctypes.

Eager torch spends most of a small query on per-operation overhead (about 20 operations: 0.25 ms
for 100 points) and a large one on memory traffic between them; a C loop does the same
arithmetic in one pass (~10 us per call, ~35-70 ns per point on this project's 2-core CPU).
Four kernels, each with a torch twin that runs wherever it cannot:
- `native_distance`: `SDFGrid.distance` for CPU float32/float64 points that need no gradient;
- `native_grouped_min` and `native_posed_min`: the closing sweep's clearances (close.py);
- `native_subcell_shares`: interpenetration's sub-cell overlap shares (interpenetration.py).
The library is compiled once per source version with the system C compiler (`$CC`, else `cc`)
into `cache_dir()/native/` (written atomically, so concurrent first uses are safe; an unwritable
cache: a folder of this process, with one warning).

`FINGAN_NATIVE=0` turns it off; without a compiler, or when the build fails, a warning says so
once and everything stays in eager torch.  Inside the grid box a distance is bitwise the eager
kernel's; outside it the added distance to the box may differ in the last bit (torch's norm sums
differently), a few 1e-8 m in float32.  The fused kernels pose points with another order of float
operations than torch's matrix products: ~1e-8 m.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import threading
import warnings
from pathlib import Path

import torch

from ..paths import cache_dir
from ..runtime import atomic_path, cache_write_failed, process_temp_dir

__all__ = [
    "native_available",
    "native_distance",
    "native_grouped_min",
    "native_posed_min",
    "native_subcell_shares",
]

_SOURCE = Path(__file__).with_name("trilinear.c")
_FLAGS = ["-O3", "-std=c99", "-fPIC", "-shared", "-pthread", "-ffp-contract=off"]
#: points (rows for the grouped minimum) per thread below which splitting the work costs more
#: than it saves
MIN_POINTS_PER_THREAD = 8_192
MIN_ROWS_PER_THREAD = 256
_STATE: dict = {"lib": None, "tried": False}
_LOCK = threading.Lock()


def _build(cc: str, out: Path) -> None:
    with atomic_path(out) as tmp:  # a half-written library never sits under the final name
        res = subprocess.run(
            [cc, *_FLAGS, str(_SOURCE), "-o", str(tmp), "-lm"], capture_output=True, text=True, timeout=120
        )
        if res.returncode != 0:
            raise RuntimeError(f"{cc} failed: {res.stderr.strip()[:500]}")


def _load():
    if os.environ.get("FINGAN_NATIVE", "1") == "0":
        return None
    with _LOCK:
        if _STATE["tried"]:
            return _STATE["lib"]
        _STATE["tried"] = True
        try:
            cc = os.environ.get("CC") or "cc"
            if shutil.which(cc) is None:
                raise RuntimeError(f"no C compiler ({cc!r} not found; set CC)")
            tag = hashlib.sha256(_SOURCE.read_bytes() + " ".join([cc, *_FLAGS, platform.machine()]).encode())
            out = cache_dir() / "native" / f"trilinear-{tag.hexdigest()[:16]}.so"
            if not out.exists():
                try:
                    _build(cc, out)
                except OSError as exc:  # read-only FINGAN_CACHE: build into a folder of this process
                    cache_write_failed("native kernel", out, exc, in_memory=False)
                    out = process_temp_dir("native") / out.name
                    _build(cc, out)
            lib = ctypes.CDLL(str(out))  # CDLL releases the GIL during calls
            ptr, i64 = ctypes.c_void_p, ctypes.c_int64
            for name in ("fingan_trilinear_distance_f32", "fingan_trilinear_distance_f64"):
                fn = getattr(lib, name)
                fn.restype = ctypes.c_int
                fn.argtypes = [ptr, i64, ptr, ptr, ptr, ptr, ctypes.c_int, i64]
            fn = lib.fingan_grouped_min_f32
            fn.restype = ctypes.c_int
            fn.argtypes = [
                ptr,
                ptr,
                i64,
                ptr,
                ptr,
                ptr,
                ptr,
                i64,
                i64,
                ptr,
                ptr,
                ptr,
                ctypes.c_float,
                ptr,
                ctypes.c_int,
                i64,
            ]
            fn = lib.fingan_posed_min_f32
            fn.restype = ctypes.c_int
            fn.argtypes = [ptr, ptr, ptr, ptr, i64, i64, ptr, ptr, ptr, ptr, ctypes.c_int, i64]
            fn = lib.fingan_subcell_shares_f32
            fn.restype = ctypes.c_int
            fn.argtypes = [
                ptr,
                ptr,
                ptr,
                ptr,
                i64,
                ptr,
                ptr,
                i64,
                ctypes.c_float,
                ptr,
                ptr,
                ptr,
                ptr,
                ctypes.c_int,
                i64,
            ]
            _STATE["lib"] = lib
        except Exception as exc:  # no compiler, read-only cache, foreign platform: stay in torch
            warnings.warn(
                f"native SDF kernel unavailable ({exc}); using eager torch (set FINGAN_NATIVE=0 to silence)",
                stacklevel=3,
            )
        return _STATE["lib"]


def _serving(grid, tensors, device) -> tuple | None:
    """(library, values, meta, strides) for a fused kernel on `grid`, or None when it cannot
    serve: not built, or some tensor not CPU float32."""
    if any(t.device.type != "cpu" or t.dtype != torch.float32 for t in tensors):
        return None
    lib = _load()
    if lib is None:
        return None
    packed, meta, strides = grid._tensors(torch.float32, device)
    return lib, grid._values(torch.float32, device, packed), meta, strides.contiguous()


def native_available() -> bool:
    """True when the native kernels are built and loaded (building them on first call)."""
    return _load() is not None


def native_distance(
    points: torch.Tensor, values: torch.Tensor, meta: torch.Tensor, strides: torch.Tensor
) -> torch.Tensor | None:
    """Distances (P,) at points (P, 3), or None when the kernel cannot serve this call (not
    built, not CPU, not float32/float64, or mixed dtypes).  Arguments as `_trilinear_distance`."""
    if points.device.type != "cpu" or points.dtype not in (torch.float32, torch.float64):
        return None
    if values.dtype != points.dtype or meta.dtype != points.dtype or strides.dtype != torch.int64:
        return None
    lib = _load()
    if lib is None:
        return None
    fn = (
        lib.fingan_trilinear_distance_f32
        if points.dtype == torch.float32
        else lib.fingan_trilinear_distance_f64
    )
    pts = points.contiguous()
    vals, m, st = values.contiguous(), meta.contiguous(), strides.contiguous()
    out = torch.empty(pts.shape[0], dtype=pts.dtype)
    if pts.shape[0]:
        fn(
            pts.data_ptr(),
            pts.shape[0],
            vals.data_ptr(),
            m.data_ptr(),
            st.data_ptr(),
            out.data_ptr(),
            torch.get_num_threads(),
            MIN_POINTS_PER_THREAD,
        )
    return out


def native_grouped_min(
    grid,
    frames: torch.Tensor,
    finger: torch.Tensor,
    centres: torch.Tensor,
    radii: torch.Tensor,
    points: torch.Tensor,
    counts: torch.Tensor,
    stop: float,
) -> torch.Tensor | None:
    """The fused `_Sweep._grouped_min` (see trilinear.c) for rows on one SDFGrid `grid`, or None
    when the kernel cannot serve (not built, not CPU float32).

    frames (S, 4, 4) world <- link; finger (S,) long; centres (F, G, 3), radii (F, G) (-inf =
    padding), points (F, G, M, 3) and counts (F, G) (the first counts[f, g] points are real) of
    each finger's sample groups.  Returns (S,) float32: the minimum sample distance, exact wherever
    it is <= stop, else a lower bound above stop."""
    serving = _serving(grid, (frames, centres, radii, points), frames.device)
    if serving is None:
        return None
    lib, values, meta, strides = serving
    fr, fi = frames.contiguous(), finger.to(torch.int64).contiguous()
    c, r, p, n = (
        centres.contiguous(),
        radii.contiguous(),
        points.contiguous(),
        counts.to(torch.int64).contiguous(),
    )
    S = fr.shape[0]
    out = torch.empty(S, dtype=torch.float32)
    if S:
        lib.fingan_grouped_min_f32(
            fr.data_ptr(),
            fi.data_ptr(),
            S,
            c.data_ptr(),
            r.data_ptr(),
            p.data_ptr(),
            n.data_ptr(),
            c.shape[1],
            p.shape[2],
            values.data_ptr(),
            meta.data_ptr(),
            strides.data_ptr(),
            float(stop),
            out.data_ptr(),
            torch.get_num_threads(),
            MIN_ROWS_PER_THREAD,
        )
    return out


def native_posed_min(
    grid, frame_a: torch.Tensor, frame_b: torch.Tensor, local: torch.Tensor, use_a: torch.Tensor
) -> torch.Tensor | None:
    """(S,) float32 minimum distance on one SDFGrid of k points per row, given in link
    coordinates (S, k, 3) and posed by frame_a (S, 4, 4) where use_a (S, k) bool, else by
    frame_b; None when the kernel cannot serve (not built, not CPU float32)."""
    serving = _serving(grid, (frame_a, frame_b, local), local.device)
    if serving is None:
        return None
    lib, values, meta, strides = serving
    fa, fb, lc = frame_a.contiguous(), frame_b.contiguous(), local.contiguous()
    ua = use_a.to(torch.uint8).contiguous()
    S, k = lc.shape[0], lc.shape[1]
    out = torch.empty(S, dtype=torch.float32)
    if S:
        lib.fingan_posed_min_f32(
            fa.data_ptr(),
            fb.data_ptr(),
            lc.data_ptr(),
            ua.data_ptr(),
            S,
            k,
            values.data_ptr(),
            meta.data_ptr(),
            strides.data_ptr(),
            out.data_ptr(),
            torch.get_num_threads(),
            MIN_ROWS_PER_THREAD,
        )
    return out


def native_subcell_shares(
    grid,
    centre: torch.Tensor,
    rot: torch.Tensor,
    d: torch.Tensor,
    dl: torch.Tensor,
    offset: torch.Tensor,
    reach: torch.Tensor,
    a: float,
) -> torch.Tensor | None:
    """Sub-cell overlap shares (N, s^3) float32 of N cells on one SDFGrid (see trilinear.c):
    centre (N, 3) world, rot (N, 3, 3) link rotations, d (N,) object distance at the centres,
    dl (N, s^3) link distances at the sub-cell centres, offset (s^3, 3) link frame and reach
    (s^3,) their lengths, a the sub-cell side (m); None when the kernel cannot serve."""
    ts = (centre, rot, d, dl, offset, reach)
    serving = _serving(grid, ts, centre.device)
    if serving is None:
        return None
    lib, values, meta, strides = serving
    c, r, dd, l, o, re = (t.contiguous() for t in ts)
    N, n_sub = l.shape
    out = torch.empty(N, n_sub, dtype=torch.float32)
    if N:
        lib.fingan_subcell_shares_f32(
            c.data_ptr(),
            r.data_ptr(),
            dd.data_ptr(),
            l.data_ptr(),
            N,
            o.data_ptr(),
            re.data_ptr(),
            n_sub,
            float(a),
            values.data_ptr(),
            meta.data_ptr(),
            strides.data_ptr(),
            out.data_ptr(),
            torch.get_num_threads(),
            MIN_ROWS_PER_THREAD,
        )
    return out
