"""fingan: Multi-FinGAN grasp sampling for the Barrett BH8-280, its annealing baseline and the paper's protocol."""

__version__ = "0.1.0"
