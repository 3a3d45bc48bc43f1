"""`lerobot-resample mix`: demos + recovery episodes at a frame ratio, as ONE LeRobotDataset.

    lerobot-resample mix --demos.repo_id=local/pick_place --demos.root=DEMOS \
        --recovery.repo_id=local/recovery --recovery.root=REC \
        --output.repo_id=local/pick_place_mix --output.root=MIX --ratio=0.2

`ratio` is the fraction of the mix's frames that come from recovery episodes; they are taken
best-scored first (the score from augment's provenance) or, with `--order=rollout`, in the order
their source rollouts ran, by `datasets.mixing`, in staging, and the mix is moved into place when
final. `--count=trainable --policy.path=<the policy to fine-tune>` counts the ratio in frames
that policy's `lerobot-train` can start a training window at. Its card is the one LeRobot's `push_to_hub` uploads (LeRobot's
card function, our provenance as its description, no local paths). With
`--output.repo_id=user/name --output.push_to_hub=true` it is uploaded by LeRobot's `push_to_hub`;
`--dry_run=true` writes the card and lists every file and tag a push creates.
"""

from lerobot.configs import parser

from ..configs.mix import MixConfig
from ..pipeline.mix import MixSummary, mix
from .common import refuse_or_exit, validate_or_exit


@parser.wrap()
def mix_main(cfg: MixConfig) -> MixSummary:
    validate_or_exit(cfg)
    summary = refuse_or_exit(mix, cfg)
    print(summary)
    return summary
