"""Policy types registered with LeRobot."""

from .coverage_critic import CoverageCriticConfig

__all__ = ["CoverageCriticConfig"]
