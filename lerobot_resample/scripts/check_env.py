"""`lerobot-resample check-env`: verify that an env type branches exactly.

Along seeded rollouts (scripted expert plus noise where the env type has one, random actions
otherwise) it snapshots at random branch points, records a continuation, contaminates the env
(random steps within the episode, then a reset to another seed), restores and replays the same
actions. Observations, rewards, termination flags and every info value must match bitwise.
"""

import sys

from lerobot.configs import parser

from ..branching.exactness import check_env
from ..configs.check_env import CheckEnvConfig
from .common import validate_or_exit


@parser.wrap()
def check_env_main(cfg: CheckEnvConfig) -> None:
    validate_or_exit(cfg)
    report = check_env(cfg)
    print(report.summary())
    if not report.exact:
        sys.exit(1)
