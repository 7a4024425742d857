import os

# The SDF grid's torch.compile'd kernel costs 5-30 s to compile per process; tests use eager
# queries (tests/test_objects_compiled.py checks the compiled kernel explicitly).
os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import pytest  # noqa: E402
import torch  # noqa: E402

# One intra-op thread for the whole suite: the tests run small batched ops, where threads only add
# synchronisation on the shared 2-core machine (the benchmarks choose their own thread count).
torch.set_num_threads(1)

from fingan.paths import shared_dir  # noqa: E402


@pytest.fixture(scope="session")
def shared():
    """The shared data folder, or skip the test when it is absent."""
    root = shared_dir()
    if not root.is_dir():
        pytest.skip(f"shared data not found at {root} (set FINGAN_SHARED)")
    return root


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory):
    """The tiny synthetic dataset of tests/synthetic_dataset.py (the trainer's and the evaluation's
    tests share it; they copy it before changing it), with the hand instance the trainer reuses."""
    from synthetic_dataset import write_synthetic_dataset

    from fingan.hand import cached_hand
    from fingan.runtime import compose

    root = tmp_path_factory.mktemp("ds") / "primitives-test"
    write_synthetic_dataset(root, cached_hand(compose("train", ["profile=tiny"]).hand))
    return root
