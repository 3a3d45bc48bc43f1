from .configuration_coverage_critic import CoverageCriticConfig
from .modeling_coverage_critic import CoverageCriticPolicy
from .processor_coverage_critic import make_coverage_critic_pre_post_processors

__all__ = ["CoverageCriticConfig", "CoverageCriticPolicy", "make_coverage_critic_pre_post_processors"]
