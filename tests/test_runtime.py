"""Atomic writes (fingan.runtime): all or nothing, with a plain file's permissions."""

import os

import pytest

from fingan.runtime import atomic_path, atomic_write_text


def test_atomic_write_has_plain_file_permissions(tmp_path):
    path = tmp_path / "sub" / "out.txt"
    atomic_write_text(path, "hello")
    mask = os.umask(0)
    os.umask(mask)
    assert path.read_text() == "hello"
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600


def test_failed_block_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "out.txt"
    atomic_write_text(path, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_display_path_names_repository_and_shared_paths_portably():
    from fingan.paths import REPO_ROOT, display_override, display_path, machine_paths, shared_dir

    assert display_path(REPO_ROOT / "reports" / "shared") == "reports/shared"
    assert display_path(REPO_ROOT) == "."
    assert display_path(shared_dir() / "datasets" / "egad") == "../shared/datasets/egad"
    assert display_path("/scratch/exp/ycbint") == "/scratch/exp/ycbint"  # left as given ...
    assert display_path("multirun/x") == "multirun/x"  # relative: as given
    assert (
        display_override(f"dataset.root={shared_dir()}/datasets/ycb") == "dataset.root=../shared/datasets/ycb"
    )
    assert display_override(f"report.inputs=[{REPO_ROOT}/a,/scratch/b]") == "report.inputs=[a,/scratch/b]"
    assert display_override("eval.threads=1") == "eval.threads=1" and display_override("profile") == "profile"
    assert machine_paths("checkpoint=/scratch/exp/ycbint") == ["/scratch/exp/ycbint"]  # ... and flagged
    assert machine_paths(display_override(f"dataset.root={shared_dir()}/d")) == []


def test_stale_temporaries_are_removed_and_live_ones_kept(tmp_path):
    from fingan.runtime import PROCESS_START, remove_stale_temporaries

    with atomic_path(tmp_path / "last.pt") as live:  # a write of this process, in progress
        live.write_bytes(b"new")
        stale = tmp_path / ".last.pt.k1ll3d_x.tmp"  # what a run killed mid-save left
        stale.write_bytes(bytes(1024))
        os.utime(stale, (PROCESS_START - 60, PROCESS_START - 60))
        mine = tmp_path / ".notes.tmp"  # not the pattern of atomic_path: someone else's file
        mine.write_text("keep")
        os.utime(mine, (0, 0))
        assert remove_stale_temporaries(tmp_path) == [stale]
        assert live.exists() and mine.exists()
    assert (tmp_path / "last.pt").read_bytes() == b"new"
    # shared caches: by age, since other processes started before this one may be writing
    old = tmp_path / ".grid.npz.abcd1234.tmp"
    old.write_bytes(b"x")
    os.utime(old, (PROCESS_START - 7200, PROCESS_START - 7200))
    assert remove_stale_temporaries(tmp_path, min_age_s=3600) == [old]


def test_sha256_sidecar_round_trip(tmp_path):
    import hashlib

    from fingan.runtime import file_sha256, read_sha256_sidecar, sha256_sidecar, write_sha256_sidecar

    path = tmp_path / "w.pt"
    path.write_bytes(b"weights")
    assert read_sha256_sidecar(path) is None
    digest = write_sha256_sidecar(path)
    assert digest == file_sha256(path) == hashlib.sha256(b"weights").hexdigest() == read_sha256_sidecar(path)
    assert sha256_sidecar(path).read_text() == f"{digest}  w.pt\n"  # `sha256sum -c` reads it


def test_git_revision_is_the_one_at_the_first_call(monkeypatch):
    """run.json, written when a long run ends, names the revision the run started from: later
    commits (here: git failing outright) do not relabel it."""
    from fingan import runtime

    runtime.git_revision.cache_clear()
    first = runtime.git_revision()

    def moved(*args, **kwargs):
        raise RuntimeError("HEAD moved")

    monkeypatch.setattr(runtime.subprocess, "run", moved)
    assert runtime.git_revision() == first
    runtime.git_revision.cache_clear()
    assert runtime.git_revision() == "unknown"  # uncached, the failure is seen
    monkeypatch.undo()
    runtime.git_revision.cache_clear()
