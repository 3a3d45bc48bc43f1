"""Policy types registered with LeRobot (`coverage_critic`), and how this project loads any other
LeRobot policy: the checkpoint checked and loaded with its processors (`loading`), its normaliser
stats read without importing anything (`normalizer_stats`), and which types it can branch
(`support`)."""

from .coverage_critic import CoverageCriticConfig

__all__ = ["CoverageCriticConfig"]
