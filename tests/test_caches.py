"""On-disk caches that processes share: a cache file never runs code when loaded, and a cache
that cannot be written (read-only or missing FINGAN_CACHE) keeps its results in memory with one
warning per cache."""

from __future__ import annotations

import os
import warnings

import pytest
import torch


class _Payload:
    """Unpickling this calls os.mkdir(marker): the marker's existence shows that a load ran code."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def test_hand_cell_table_cache_refuses_code_and_survives_an_unwritable_cache(tmp_path, monkeypatch):
    from fingan import runtime
    from fingan.grasp.interpenetration import cell_table, cell_table_file
    from fingan.hand import load_hand

    monkeypatch.setattr(runtime, "_CACHE_WARNED", set())
    cfg_hand = runtime.compose("train", ["profile=tiny"]).hand
    # 1. a file dropped in the shared cache that carries pickled code: refused, rebuilt, replaced
    monkeypatch.setenv("FINGAN_CACHE", str(tmp_path / "cache"))
    hand = load_hand(cfg_hand)
    disk = cell_table_file(hand)
    disk.parent.mkdir(parents=True)
    marker = tmp_path / "code-ran"
    torch.save({"centres": [_Payload(marker)], "dls": [], "prone": torch.zeros(1)}, disk)
    with pytest.warns(UserWarning, match="unusable hand cell-table cache"):
        table = cell_table(hand)
    assert not marker.exists()
    assert len(torch.load(disk, weights_only=True)["centres"]) == len(hand.link_names)  # tensors only now
    # 2. a cache that cannot be written (its folder's parent is a file): in memory, one warning per cache
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv("FINGAN_CACHE", str(blocker / "cache"))
    hand2 = load_hand(cfg_hand)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table2 = cell_table(hand2)
    msgs = [str(w.message) for w in caught if "cannot write the" in str(w.message)]
    assert sum("hand cell-table cache" in m for m in msgs) == 1
    assert sum("SDF cache" in m for m in msgs) == 1, msgs  # one grid per link, one warning
    assert torch.equal(table2.sub_dl, table.sub_dl) and torch.equal(table2.prone, table.prone)
