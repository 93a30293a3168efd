"""reap: a reproducibility pipeline for imitation learning of mushroom-picking motions."""

__version__ = "0.1.0"
