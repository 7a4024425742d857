"""The torch.compile'd SDF query kernel agrees with the eager one (slow: compiles once)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch
import trimesh

from fingan.objects import SDFSettings, build_sdf

pytestmark = pytest.mark.slow


@pytest.mark.skipif(os.environ.get("FINGAN_TEST_COMPILE", "1") == "0", reason="FINGAN_TEST_COMPILE=0")
def test_compiled_kernel_matches_eager(monkeypatch):
    # the suite turns the compiled kernel off (tests/conftest.py); this test turns it back on
    monkeypatch.setenv("FINGAN_SDF_COMPILE", "1")
    mesh = trimesh.creation.box(extents=[0.05, 0.07, 0.09])
    grid = build_sdf(mesh.vertices, mesh.faces, SDFSettings(pitch=0.004, margin=0.03))
    rng = np.random.default_rng(0)
    p = torch.tensor(rng.uniform(-0.12, 0.12, size=(4096, 3)), dtype=torch.float32)
    d_e, g_e = grid.query(p, backend="eager")
    d_c, g_c = grid.query(p, backend="compiled")
    torch.testing.assert_close(d_c, d_e, rtol=0, atol=1e-6)
    torch.testing.assert_close(g_c, g_e, rtol=0, atol=1e-5)
    grads = []
    for backend in ("eager", "compiled"):
        q = p.clone().requires_grad_(True)
        grid.query(q, backend=backend)[0].sum().backward()
        grads.append(q.grad)
    torch.testing.assert_close(grads[1], grads[0], rtol=0, atol=1e-5)
