"""`check-env`'s settings: the env type to check and the size of the check."""

from dataclasses import dataclass, field

from lerobot.envs.configs import EnvConfig

from ..branching import get_branching_backend
from ..envs import MetaworldStateEnvConfig, require_simulator
from ..errors import Refusal


@dataclass
class CheckEnvConfig:
    # The simulator to check: --env.type, then its own flags.
    env: EnvConfig = field(default_factory=MetaworldStateEnvConfig)
    # States at which to snapshot, step on, restore and replay.
    n_branch_points: int = 20
    # Steps recorded after each branch point and replayed after each restore.
    replay_steps: int = 50
    # Branch points are drawn uniformly from the first `max_branch_step` steps of an episode.
    max_branch_step: int = 150
    # Std of the random actions that drive the episode (in action units).
    noise_std: float = 0.3
    # Seed of the episode's reset and its random actions.
    seed: int = 0

    def validate(self) -> None:
        for flag, value, low in (
            ("--n_branch_points", self.n_branch_points, 1),
            ("--replay_steps", self.replay_steps, 1),
            ("--max_branch_step", self.max_branch_step, 0),
        ):
            if value < low:
                raise Refusal(f"{flag} must be >= {low}, got {value}.")
        if self.noise_std < 0:
            raise Refusal(f"--noise_std must be >= 0, got {self.noise_std}.")
        require_simulator(self.env)
        get_branching_backend(self.env.type)
