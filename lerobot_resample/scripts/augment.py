"""`lerobot-resample augment`: recovery episodes by exploratory sampling, as a LeRobotDataset.

    lerobot-resample augment --dataset.repo_id=local/pick_place --dataset.root=DEMOS \
        --policy.path=<base policy> --critic.path=<coverage critic> \
        --env.type=metaworld_state --env.task=pick-place-v3 \
        --output.repo_id=local/pick_place_recovery --output.root=OUT --n_episodes=50

The settings are `configs.augment.AugmentConfig`, the exploration loop is
`algorithm.exploration.Explorer`; `pipeline.augment` loads what a run needs, runs the source rollouts
into the crash-safe journal (`datasets.journal`) until the frame budget is reached, and builds
the recovery dataset from the journal in staging. The rollouts run in this process or, with
`--ray.num_workers=N`, on N Ray actors (`distributed.pool`), with the same result. With
`--mix.ratio` it also mixes the result with the demos (`mix`).
"""

from lerobot.configs import parser

from ..configs.augment import AugmentConfig
from ..configs.mix import MixConfig
from ..datasets.outputs import OutputRef
from ..pipeline.augment import AugmentSummary, augment, load_context
from ..pipeline.mix import mix
from .common import refuse_or_exit, validate_or_exit


@parser.wrap()
def augment_main(cfg: AugmentConfig) -> AugmentSummary:
    meta = validate_or_exit(cfg)
    ctx = refuse_or_exit(load_context, cfg, meta)
    summary = refuse_or_exit(augment, cfg, ctx)  # another writer, a resume with other settings, nothing kept
    print(f"augment: {summary.kept} recovery episodes, {summary.frames} frames -> {summary.root}")
    print(summary.table())
    if cfg.mix.ratio is not None:
        mix_cfg = MixConfig(
            demos=cfg.dataset,
            recovery=cfg.output,
            output=OutputRef(cfg.mix_ref.repo_id, cfg.mix_ref.root),
            ratio=cfg.mix.ratio,
            policy_path=cfg.policy_path,  # its normaliser stats go into the mix (MixConfig.stats)
            overwrite=cfg.overwrite,
        )
        print(refuse_or_exit(mix, mix_cfg))
    return summary
