"""Configuration of the conservative coverage function C(s, a) (RESample, paper eq. 3)."""

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig
from safetensors import safe_open

from ...errors import Refusal

TERMINAL_VALUES = ("absorbing", "zero")
BOOTSTRAPS = ("policy", "dataset")


# The cache's tensor of base-policy samples, (frames, M, chunk_length, action_dim).
SAMPLES_KEY = "policy_samples"


@PreTrainedConfig.register_subclass("coverage_critic")
@dataclass
class CoverageCriticConfig(PreTrainedConfig):
    """`--policy.type=coverage_critic`.

    Trained on demonstration transitions (s, a, s') with

        L = (C(s,a) - y)^2 + alpha * (mean_{ã~π(s)} C(s,ã) - C(s,a)) [+ alpha * mean_{u~U} C(s,u)],
        y = 1 + gamma * mean_{a'~π(s')} C_target(s', a')      (bootstrap="policy", eq. 3)
        y = 1 + gamma * C_target(s', a'_demo)                 (bootstrap="dataset", in-sample)

    where the base-policy samples ã, a' come from a cache (`sample_cache`) built once by
    `lerobot-resample train-critic`. C is bounded to [0, 1/(1-gamma)]; `coverage()` returns the
    normalised c = (1-gamma) * C in [0, 1].
    """

    # Steps per scored action: `a` is a chunk a_{t:t+chunk_length}, s' the state chunk_length later.
    chunk_length: int = 1
    # Discount of the temporal target; C is bounded to [0, 1/(1-gamma)].
    gamma: float = 0.99
    # Weight of the conservative term that pushes base-policy actions down.
    alpha: float = 1.0
    # Polyak rate of the target network, updated after every optimiser step.
    tau: float = 0.005
    # M: base-policy action samples per dataset frame, drawn once into the cache.
    n_policy_samples: int = 8
    # U: uniform random action chunks per state (within the demo actions' range), pushed down
    # with weight alpha as well, as CQL does with its uniform proposal. 0 is the paper's eq. 3,
    # whose push-down only sees base-policy samples: then C is unconstrained at actions far from
    # both the demos and the policy, where an MLP extrapolates.
    uniform_samples: int = 0
    # Bootstrap at the end of a demo (success): "absorbing" uses the maximal value 1/(1-gamma),
    # "zero" gives y = 1.
    terminal_value: str = "absorbing"
    # The action at s' in the target: "dataset" (the demo's own next chunk, SARSA/IQL-style
    # in-sample learning; the default, best measured) or "policy" (base-policy samples, eq. 3 as
    # written). With "policy" the conservative term pushes down exactly what the target bootstraps
    # from, so value barely propagates along the demos (docs/method.md, "The coverage critic").
    bootstrap: str = "dataset"
    # Widths of the MLP's hidden layers.
    hidden_dims: tuple[int, ...] = (256, 256)
    # Safetensors file of base-policy samples (frames, M, chunk_length, action_dim) for training.
    sample_cache: str | None = None
    # Fingerprint of the base policy checkpoint the samples came from (`train-critic` fills it in);
    # `augment` refuses the critic beside another base policy.
    base_policy: str | None = None

    # Adam learning rate.
    optimizer_lr: float = 1e-4
    # Adam weight decay.
    optimizer_weight_decay: float = 0.0
    # Gradient norm clip.
    optimizer_grad_clip_norm: float = 10.0

    # The model normalises its inputs itself (buffers from the dataset stats): the cached samples
    # never pass through a processor, and `augment` scores raw env observations and actions.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )
    push_to_hub: bool = False

    def __post_init__(self):
        super().__post_init__()
        if not (math.isfinite(self.alpha) and self.alpha >= 0):
            raise Refusal(f"--policy.alpha must be finite and >= 0, got {self.alpha}.")
        if not 0 <= self.gamma < 1:
            raise Refusal(f"--policy.gamma must be in [0, 1), got {self.gamma}.")
        if not 0 < self.tau <= 1:
            raise Refusal(f"--policy.tau must be in (0, 1], got {self.tau}.")
        if self.n_policy_samples < 1:
            raise Refusal(f"--policy.n_policy_samples (M) must be >= 1, got {self.n_policy_samples}.")
        if self.uniform_samples < 0:
            raise Refusal(f"--policy.uniform_samples must be >= 0, got {self.uniform_samples}.")
        if self.chunk_length < 1:
            raise Refusal(f"--policy.chunk_length must be >= 1, got {self.chunk_length}.")
        if self.terminal_value not in TERMINAL_VALUES:
            raise Refusal(
                f"--policy.terminal_value must be one of {TERMINAL_VALUES}, got {self.terminal_value!r}."
            )
        if self.bootstrap not in BOOTSTRAPS:
            raise Refusal(f"--policy.bootstrap must be one of {BOOTSTRAPS}, got {self.bootstrap!r}.")
        if not self.hidden_dims or min(self.hidden_dims) < 1:
            raise Refusal(f"--policy.hidden_dims must be positive sizes, got {self.hidden_dims}.")
        for name, lowest, value in (
            ("optimizer_lr", "> 0", self.optimizer_lr),
            ("optimizer_weight_decay", ">= 0", self.optimizer_weight_decay),
            ("optimizer_grad_clip_norm", "> 0", self.optimizer_grad_clip_norm),
        ):
            if not (math.isfinite(value) and (value > 0 if lowest == "> 0" else value >= 0)):
                raise Refusal(f"--policy.{name} must be finite and {lowest}, got {value}.")
        if self.sample_cache is not None and Path(self.sample_cache).is_file():
            self._take_sample_shape_from_cache()

    def _take_sample_shape_from_cache(self) -> None:
        """M and the chunk length are the cache's (`lerobot-train --policy.type=coverage_critic
        --policy.sample_cache=PATH` needs no flag repeated to match the cache it trains from)."""
        with safe_open(str(self.sample_cache), "pt") as f:
            _, samples, length, _ = f.get_slice(SAMPLES_KEY).get_shape()
        if (samples, length) != (self.n_policy_samples, self.chunk_length):
            logging.info(
                "coverage_critic: n_policy_samples=%d and chunk_length=%d, as in --policy.sample_cache.",
                samples,
                length,
            )
        self.n_policy_samples, self.chunk_length = samples, length

    @property
    def max_value(self) -> float:
        return 1.0 / (1.0 - self.gamma)

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if self.image_features:
            raise Refusal(
                "coverage_critic scores state observations; image inputs are not supported yet: "
                f"drop {sorted(self.image_features)} (e.g. with --policy.input_features)."
            )
        if not (self.robot_state_feature or self.env_state_feature):
            raise Refusal("coverage_critic needs observation.state or observation.environment_state.")
        if self.action_feature is None:
            raise Refusal("coverage_critic needs an `action` output feature.")

    # Transitions are assembled from the cache's in-memory demo columns by frame `index`
    # (see `CoverageCriticPolicy.forward`), so the dataset is read without delta timestamps.
    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None
