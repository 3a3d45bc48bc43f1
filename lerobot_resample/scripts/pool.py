"""`lerobot-resample pool`: paired comparisons pooled over several experiments' results JSONs.

    lerobot-resample pool --results='[docs/results/protocol_push10k.json,docs/results/confirm_push10k.json]' \
        --first=resample [--control=more_demos --reference=refine]

Each pair stays inside its own file, task and training seed (`experiment/pooling.py`); the test is
the reports' exact McNemar test (on the first fine-tune of each condition). Conditions with fine-tune
replicates are also compared over those (the sign-flip test, `evaluation/stats.py:replicated_test`).
"""

import json
from pathlib import Path

from lerobot.configs import parser

from ..configs.pool import PoolConfig
from ..errors import Refusal
from ..experiment.pooling import fraction_line, outcomes, pool, replicated_line, replicated_rows, summary
from .common import refuse_or_exit, validate_or_exit


def pooled_summary(cfg: PoolConfig) -> str:
    results = [json.loads(Path(path).read_text()) for path in cfg.results]
    files = [outcomes(r, Path(path).stem) for r, path in zip(results, cfg.results, strict=True)]
    pooled = pool(files)
    for flag, condition in (
        ("--first", cfg.first),
        ("--control", cfg.control),
        ("--reference", cfg.reference),
    ):
        if condition is not None and condition not in pooled:
            raise Refusal(f"{flag}={condition} is not a condition of every file (shared: {sorted(pooled)}).")
    lines = summary(pooled, cfg.first)
    if cfg.control is not None:
        lines += "\n" + fraction_line(pooled, cfg.first, cfg.reference, cfg.control)
    for row in replicated_rows(results, cfg.first):
        lines += "\n" + replicated_line(row, cfg.first)
    return lines


@parser.wrap()
def pool_main(cfg: PoolConfig) -> None:
    validate_or_exit(cfg)
    print(refuse_or_exit(pooled_summary, cfg))
