from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_pre_post_processors

from .configuration_coverage_critic import CoverageCriticConfig


def make_coverage_critic_pre_post_processors(
    config: CoverageCriticConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """LeRobot's default pair (rename, batch, device; identity normalisation by the config's
    mapping: the model normalises its own inputs)."""
    return make_default_pre_post_processors(config, dataset_stats)
