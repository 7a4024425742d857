"""fingan.paths.resolve: the one rule for a path in a config (docs/conventions.md, "Paths")."""

import os

import pytest

from fingan import paths
from fingan.paths import REPO_ROOT, display_path, resolve


@pytest.fixture
def places(tmp_path, monkeypatch):
    """A working directory and a shared data folder, both in tmp_path (the repository is the real one)."""
    cwd, shared = tmp_path / "work", tmp_path / "shared"
    cwd.mkdir()
    shared.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("FINGAN_SHARED", str(shared))
    return cwd, shared


def test_absolute_path_is_taken_as_is(places, tmp_path):
    f = tmp_path / "a.txt"
    f.write_text("x")
    assert resolve(f) == f.resolve()
    with pytest.raises(FileNotFoundError, match="does not exist"):
        resolve(tmp_path / "nope.txt")
    assert resolve(tmp_path / "nope", must_exist=False) == (tmp_path / "nope").resolve()


def test_home_is_expanded(places, monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "w.pth").write_text("x")
    assert resolve("~/w.pth") == (tmp_path / "w.pth").resolve()


def test_relative_path_working_dir_then_repository_then_shared(places):
    cwd, shared = places
    # only in the repository (cwd elsewhere): the repository's
    assert resolve("conf/train.yaml") == (REPO_ROOT / "conf" / "train.yaml").resolve()
    # in the working directory too: the working directory's wins
    (cwd / "conf").mkdir()
    (cwd / "conf" / "train.yaml").write_text("x")
    assert resolve("conf/train.yaml") == (cwd / "conf" / "train.yaml").resolve()
    # only in the shared data folder
    (shared / "assets").mkdir()
    (shared / "assets" / "hand.urdf").write_text("x")
    assert resolve("assets/hand.urdf") == (shared / "assets" / "hand.urdf").resolve()


def test_dot_dot_shared_names_the_shared_folder_wherever_it_is(places):
    _, shared = places
    (shared / "datasets" / "ycb").mkdir(parents=True)
    assert resolve("../shared/datasets/ycb") == (shared / "datasets" / "ycb").resolve()
    # the inverse of the name a published README gives it
    assert display_path(resolve("../shared/datasets/ycb")) == "../shared/datasets/ycb"


def test_missing_path_names_every_place_tried(places):
    cwd, shared = places
    with pytest.raises(FileNotFoundError) as err:
        resolve("no/such/file.npz", what="image")
    msg = str(err.value)
    assert msg.startswith("image no/such/file.npz not found")
    for base in (cwd, REPO_ROOT, shared):
        assert str(base / "no" / "such" / "file.npz") in msg
    # a folder to be created: relative to the repository root
    assert resolve("data/cache/new", must_exist=False) == (REPO_ROOT / "data" / "cache" / "new").resolve()


def test_callers_follow_the_rule(places, tmp_path):
    """The dataset root, the hand URDF and the simulate input resolve the same way (they used to have
    four different rules)."""
    from fingan.hand.model import resolve_urdf
    from fingan.objects.datasets import resolve_root

    cwd, shared = places
    (shared / "datasets" / "egad" / "egad_eval_set").mkdir(parents=True)
    assert (
        resolve_root({"root": "../shared/datasets/egad"}, "egad") == (shared / "datasets" / "egad").resolve()
    )
    (cwd / "local_egad").mkdir()
    assert resolve_root({"root": "local_egad"}, "egad") == (cwd / "local_egad").resolve()  # working dir first
    with pytest.raises(FileNotFoundError, match="dataset.root=nope does not exist"):
        resolve_root({"root": "nope"}, "egad")
    (shared / "h.urdf").write_text("<robot/>")
    assert resolve_urdf("h.urdf") == (shared / "h.urdf").resolve()
    with pytest.raises(FileNotFoundError, match="missing/hand.urdf.*FINGAN_SHARED"):
        resolve_urdf("missing/hand.urdf")
    assert paths.shared_dir() == shared.resolve() and os.getcwd() == str(cwd)
