import pytest

from fingan.paths import shared_dir


@pytest.fixture(scope="session")
def shared():
    """The shared data folder, or skip the test when it is absent."""
    root = shared_dir()
    if not root.is_dir():
        pytest.skip(f"shared data not found at {root} (set FINGAN_SHARED)")
    return root
