"""The conservative coverage function C(s, a) as a LeRobot policy (RESample, paper eq. 3)."""

import copy

import torch
from lerobot.configs import FeatureType
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from ...errors import Refusal
from .configuration_coverage_critic import CoverageCriticConfig

STD_EPS = 1e-6


class _Standardizer(nn.Module):
    """(x - mean) / std with the statistics stored in the checkpoint."""

    def __init__(self, dim: int, stats: dict | None):
        super().__init__()
        mean = torch.zeros(dim) if stats is None else torch.as_tensor(stats["mean"], dtype=torch.float32)
        std = torch.ones(dim) if stats is None else torch.as_tensor(stats["std"], dtype=torch.float32)
        self.register_buffer("mean", mean.reshape(dim))
        self.register_buffer("std", std.reshape(dim))

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.mean) / (self.std + STD_EPS)


def _mlp(in_dim: int, hidden_dims: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden_dims:
        layers += [nn.Linear(in_dim, width), nn.LayerNorm(width), nn.ReLU()]
        in_dim = width
    layers.append(nn.Linear(in_dim, 1))
    return nn.Sequential(*layers)


def mlp_parameter_count(in_dim: int, hidden_dims: tuple[int, ...]) -> int:
    """Parameters of `_mlp(in_dim, hidden_dims)`: each hidden layer's weights, bias and LayerNorm."""
    count = 0
    for width in hidden_dims:
        count += in_dim * width + 3 * width
        in_dim = width
    return count + in_dim + 1


class CoverageCriticPolicy(PreTrainedPolicy):
    config_class = CoverageCriticConfig
    name = "coverage_critic"

    def __init__(self, config: CoverageCriticConfig, dataset_stats: dict | None = None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.observation_keys = sorted(
            key
            for key, ft in config.input_features.items()
            if ft.type in (FeatureType.STATE, FeatureType.ENV)
        )
        self.action_dim = config.action_feature.shape[0]
        stats = dataset_stats or {}
        self.standardizers = nn.ModuleDict(
            {
                key.replace(".", "__"): _Standardizer(config.input_features[key].shape[0], stats.get(key))
                for key in self.observation_keys
            }
        )
        self.action_standardizer = _Standardizer(self.action_dim, stats.get(ACTION))
        in_dim = sum(config.input_features[k].shape[0] for k in self.observation_keys)
        in_dim += config.chunk_length * self.action_dim
        self.net = _mlp(in_dim, tuple(config.hidden_dims))
        self.target_net = copy.deepcopy(self.net).requires_grad_(False)
        # Training data, loaded from the sample cache on the first forward.
        self._policy_samples: Tensor | None = None
        self._demo = None
        self._action_low = self._action_high = None

    # ---- scoring -------------------------------------------------------------------------

    def _features(self, observation: dict[str, Tensor], actions: Tensor) -> Tensor:
        """observation[k]: (B, D_k) raw; actions: (B, *S, L, A) raw -> (B, *S, in_dim)."""
        sample_shape = actions.shape[1:-2]
        obs = torch.cat(
            [self.standardizers[k.replace(".", "__")](observation[k]) for k in self.observation_keys], dim=-1
        )
        obs = obs.reshape(obs.shape[0], *([1] * len(sample_shape)), obs.shape[-1]).expand(
            obs.shape[0], *sample_shape, obs.shape[-1]
        )
        act = self.action_standardizer(actions).flatten(-2)
        return torch.cat([obs, act], dim=-1)

    def _value(self, net: nn.Module, observation: dict[str, Tensor], actions: Tensor) -> Tensor:
        """C(s, a) in [0, 1/(1-gamma)], shape (B, *S)."""
        return torch.sigmoid(net(self._features(observation, actions)).squeeze(-1)) * self.config.max_value

    @torch.no_grad()
    def coverage(self, observation: dict[str, Tensor], actions: Tensor) -> Tensor:
        """Normalised coverage c = (1-gamma) C(s, a) in [0, 1] for raw observations and actions.

        observation: `{key: (B, D)}` for the critic's observation keys (extra keys are ignored);
        actions: (B, L, A), or (B, A) when chunk_length is 1, or (B, K, L, A) for K candidates
        per state. Returns (B,) or (B, K).
        """
        if actions.ndim == 2:
            actions = actions.unsqueeze(1)
        device = next(self.parameters()).device
        observation = {k: observation[k].to(device, torch.float32) for k in self.observation_keys}
        return self._value(self.net, observation, actions.to(device, torch.float32)) / self.config.max_value

    # ---- training ------------------------------------------------------------------------

    def _load_training_cache(self) -> None:
        from ...algorithm.transitions import DemoTransitions
        from .sample_cache import load_cache

        cfg = self.config
        if cfg.sample_cache is None:
            raise Refusal(
                "Training coverage_critic needs cached base-policy samples: build them with "
                "`lerobot-resample train-critic` (which passes them on), or pass "
                "--policy.sample_cache=PATH to a cache it built."
            )
        samples, columns = load_cache(cfg.sample_cache)
        expected = (cfg.n_policy_samples, cfg.chunk_length, self.action_dim)
        if tuple(samples.shape[1:]) != expected:
            raise Refusal(
                f"--policy.sample_cache holds samples of shape (frames, M, L, A) = {tuple(samples.shape)}, "
                f"the critic expects (frames, {', '.join(map(str, expected))}): rebuild the cache "
                "or set --policy.n_policy_samples / --policy.chunk_length to match."
            )
        missing = [k for k in (*self.observation_keys, ACTION, "episode_index") if k not in columns]
        if missing:
            raise Refusal(
                f"--policy.sample_cache={cfg.sample_cache} lacks the demo columns {missing}: rebuild it "
                "with `lerobot-resample train-critic`."
            )
        self._policy_samples = samples
        demo_actions = columns[ACTION].float()
        self._action_low, self._action_high = demo_actions.amin(0), demo_actions.amax(0)
        observation = {k: columns[k].float() for k in self.observation_keys}
        self._demo = DemoTransitions(observation, demo_actions, columns["episode_index"], cfg.chunk_length)

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Loss of paper eq. 3 on the demo transitions starting at the batch's frame `index`es.

        Observations, action chunks and s' come from the demo columns stored in the sample cache
        (held in memory), so the dataset only has to deliver `index`.
        """
        cfg = self.config
        if self._demo is None:
            self._load_training_cache()
        device = batch["index"].device
        index = batch["index"].long().cpu()
        next_index = self._demo.next_index[index]
        state = {k: v.to(device) for k, v in self._demo.state(index, self.observation_keys).items()}
        next_state = {k: v.to(device) for k, v in self._demo.state(next_index, self.observation_keys).items()}
        actions = self._demo.actions[index].to(device)
        terminal = self._demo.terminal[index].to(device)
        samples_here = self._policy_samples[index].to(device)
        samples_next = self._policy_samples[next_index].to(device)

        value = self._value(self.net, state, actions)
        with torch.no_grad():
            if cfg.bootstrap == "dataset":  # the demo's own next chunk
                next_actions = self._demo.actions[next_index].to(device)
                next_value = self._value(self.target_net, next_state, next_actions)
            else:  # base-policy samples at s' (eq. 3)
                next_value = self._value(self.target_net, next_state, samples_next).mean(-1)
            terminal_bootstrap = cfg.max_value if cfg.terminal_value == "absorbing" else 0.0
            target = 1.0 + cfg.gamma * torch.where(
                terminal, torch.full_like(next_value, terminal_bootstrap), next_value
            )
        policy_value = self._value(self.net, state, samples_here).mean(-1)
        td_loss = (value - target) ** 2
        conservative = cfg.alpha * (policy_value - value)
        if cfg.uniform_samples:
            shape = (len(index), cfg.uniform_samples, cfg.chunk_length, self.action_dim)
            low, high = self._action_low.to(device), self._action_high.to(device)
            uniform = low + (high - low) * torch.rand(shape, device=device)
            uniform_value = self._value(self.net, state, uniform).mean(-1)
            conservative = conservative + cfg.alpha * uniform_value
        loss = td_loss + conservative
        info = {
            "td_loss": td_loss.mean().item(),
            "conservative_gap": (policy_value - value).mean().item() / cfg.max_value,
            "c_demo": value.mean().item() / cfg.max_value,
            "c_policy": policy_value.mean().item() / cfg.max_value,
        }
        if cfg.uniform_samples:
            info["c_uniform"] = uniform_value.mean().item() / cfg.max_value
        return (loss if reduction == "none" else loss.mean()), info

    @torch.no_grad()
    def update(self) -> None:
        """Polyak step of the target network; lerobot-train calls it after every optimiser step."""
        for target, online in zip(self.target_net.parameters(), self.net.parameters(), strict=True):
            target.lerp_(online, self.config.tau)

    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for name, p in self.named_parameters() if not name.startswith("target_net.")]

    def reset(self) -> None:
        pass

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        raise NotImplementedError("coverage_critic scores state-action pairs; it does not act.")

    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        raise NotImplementedError("coverage_critic scores state-action pairs; it does not act.")
