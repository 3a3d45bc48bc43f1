"""`eval`'s settings: the env, the episodes (as `lerobot-eval` spells them), the seed and the output."""

from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig

from ..datasets import outputs
from ..distributed.config import RayConfig
from ..envs import MetaworldStateEnvConfig
from ..envs.compatibility import check_policy_fits_env
from ..errors import Refusal
from ..evaluation.rollouts import EVAL_SEED, INFO, eval_output_bytes
from ..policies.support import check_rollout_support
from ..utils.inputs import check_checkpoint, requested_device
from ..utils.names import check_folder
from ..utils.paths import PathFlags


@dataclass
class EvalEpisodes:
    """`--eval.*`, spelled as `lerobot-eval` spells them."""

    # Episodes to run; episode i resets with --seed + i.
    n_episodes: int = 50
    # Episodes run in lockstep, one batched policy call per step; outcomes do not depend on it.
    batch_size: int = 1


@dataclass
class EvalConfig(PathFlags):
    # The simulator to evaluate in: --env.type, then that type's own flags (--env.task, ...).
    env: EnvConfig = field(default_factory=MetaworldStateEnvConfig)
    # How many episodes, and how many run side by side (--eval.n_episodes, --eval.batch_size).
    eval: EvalEpisodes = field(default_factory=EvalEpisodes)
    # Episode i resets the env (and torch) with seed + i; disjoint from collect's and augment's seeds.
    seed: int = EVAL_SEED
    # Where eval_info.json and rollouts.npz are written.
    output_dir: str = "outputs/eval"
    # Replace an evaluation that --output_dir already holds.
    overwrite: bool = False
    # Where the episodes run: here (`--ray.num_workers=0`) or in batches on N Ray actors, same outcomes.
    ray: RayConfig = field(default_factory=RayConfig)
    # Filled from --policy.path.
    policy_path: str | None = None

    PATH_FLAGS: ClassVar[dict[str, str]] = {"policy": "policy_path"}

    def validate(self) -> PreTrainedConfig:
        self.ray.validate()
        if self.eval.n_episodes < 1:
            raise Refusal(f"--eval.n_episodes must be >= 1, got {self.eval.n_episodes}.")
        if self.eval.batch_size < 1:
            raise Refusal(f"--eval.batch_size must be >= 1, got {self.eval.batch_size}.")
        if self.seed < 0:
            raise Refusal(f"--seed must be >= 0 (episode i resets with seed + i), got {self.seed}.")
        check_folder(self.output_dir, "--output_dir")
        if Path(self.output_dir).exists() and not Path(self.output_dir).is_dir():
            raise Refusal(f"--output_dir={self.output_dir} is a file: choose a folder.")
        if self.policy_path:
            outputs.check_apart("--output_dir", Path(self.output_dir), {"--policy.path": self.policy_path})
        if Path(self.output_dir, INFO).exists() and not self.overwrite:
            raise Refusal(
                f"--output_dir={self.output_dir} already holds an evaluation: pass --overwrite=true "
                "or choose another folder."
            )
        outputs.check_free_space(
            Path(self.output_dir),
            eval_output_bytes(self.env, self.eval.n_episodes),
            "--output_dir",
            f"the rollouts of {self.eval.n_episodes} episodes at most",
        )
        check_rollout_support(self.policy_path, "--policy.path")
        requested_device(self.path_overrides["policy"])
        policy_cfg = check_checkpoint(
            self.policy_path, "--policy.path", overrides=self.path_overrides["policy"]
        )
        check_policy_fits_env(policy_cfg, self.env, self.policy_path)
        policy_cfg.pretrained_path = Path(self.policy_path)  # make_policy loads weights only when this is set
        return policy_cfg
