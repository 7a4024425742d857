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
    assert display_path("/tmp/exp/ycbint") == "/tmp/exp/ycbint"            # left as given ...
    assert display_path("multirun/x") == "multirun/x"                      # relative: as given
    assert display_override(f"dataset.root={shared_dir()}/datasets/ycb") == "dataset.root=../shared/datasets/ycb"
    assert display_override(f"report.inputs=[{REPO_ROOT}/a,/tmp/b]") == "report.inputs=[a,/tmp/b]"
    assert display_override("eval.threads=1") == "eval.threads=1" and display_override("profile") == "profile"
    assert machine_paths("checkpoint=/tmp/exp/ycbint") == ["/tmp/exp/ycbint"]   # ... and flagged
    assert machine_paths(display_override(f"dataset.root={shared_dir()}/d")) == []
