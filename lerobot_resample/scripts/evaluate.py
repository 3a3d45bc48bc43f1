"""`lerobot-resample eval`: success rate of any LeRobot policy on fixed seeds, with its rollouts.

    lerobot-resample eval --policy.path=<checkpoint> --env.type=metaworld_state \
        --env.task=pick-place-v3 --eval.n_episodes=50 --output_dir=outputs/eval/base

The flags are lerobot-eval's (`--eval.n_episodes`, `--eval.batch_size`, `--policy.device`, any other
`--policy.<field>` over the checkpoint's config). The episodes, their seeds and the files written are
`experiment.evaluation`'s.
"""

import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig

from ..configs.distributed import RayConfig
from ..datasets import outputs
from ..distributed.pool import WorkerFailed
from ..envs import MetaworldStateEnvConfig
from ..envs.compatibility import check_policy_fits_env
from ..errors import Refusal
from ..experiment.evaluation import EVAL_SEED, INFO, eval_output_bytes, evaluate_policy
from ..utils.inputs import check_checkpoint
from ..utils.locks import OutputLock
from ..utils.names import check_folder
from ..utils.paths import PathFlags
from .common import refuse_or_exit, validate_or_exit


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
        policy_cfg = check_checkpoint(
            self.policy_path, "--policy.path", overrides=self.path_overrides["policy"]
        )
        check_policy_fits_env(policy_cfg, self.env, self.policy_path)
        policy_cfg.pretrained_path = Path(self.policy_path)  # make_policy loads weights only when this is set
        return policy_cfg


def evaluate(cfg: EvalConfig, policy_cfg: PreTrainedConfig | None = None) -> dict:
    """Runs the episodes, writes `eval_info.json` and `rollouts.npz`, returns the info dict.

    Raises:
        Refusal: bad settings (naming the flag), or another run is writing `--output_dir`.
    """
    policy_cfg = policy_cfg or cfg.validate()
    out = Path(cfg.output_dir)
    with OutputLock(out, "--output_dir"), outputs.removed_if_disk_fills(out, "--output_dir"):
        return evaluate_policy(
            policy_cfg,
            cfg.env,
            cfg.eval.n_episodes,
            cfg.seed,
            Path(cfg.output_dir),
            cfg.eval.batch_size,
            cfg.ray,
        )


@parser.wrap()
def eval_main(cfg: EvalConfig) -> dict:
    policy_cfg = validate_or_exit(cfg)
    try:
        info = refuse_or_exit(evaluate, cfg, policy_cfg)
    except WorkerFailed as err:  # a Ray worker raised: its error, not a traceback of the pool
        logging.error(str(err))
        sys.exit(1)
    agg = info["overall"]
    low, high = agg["wilson_95"]
    logging.info("eval: %d/%d successes", agg["successes"], agg["n_episodes"])
    print(
        f"success {agg['pc_success']:.1f} % ({agg['successes']}/{agg['n_episodes']}), 95 % Wilson "
        f"[{100 * low:.1f}, {100 * high:.1f}], {agg['eval_s']:.0f} s -> {cfg.output_dir}"
    )
    return info
