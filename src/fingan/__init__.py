"""fingan: Multi-FinGAN grasp sampling for the Barrett BH8-280, its annealing baseline and the paper's protocol."""

__version__ = "0.1.0"

# The config groups' typed schemas (conf/*/ name them in their defaults lists) must be in Hydra's
# ConfigStore before any config is composed: every entry point and test imports this package first.
from . import schemas as _schemas  # noqa: E402

_schemas.register()
