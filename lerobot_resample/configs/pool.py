"""`pool`'s settings: the results JSONs to pool and the condition compared with every other."""

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import Refusal


@dataclass
class PoolConfig:
    # Results JSONs written by `experiment` (`docs/results/<name>.json`), as a list: '[a.json,b.json]'.
    results: list[str] = field(default_factory=list)
    # The condition compared with every other.
    first: str = "resample"
    # With --reference: also print --first's effect over --reference as a fraction of this positive
    # control's (e.g. more_demos), with a paired bootstrap interval.
    control: str | None = None
    # The condition both effects are measured from (e.g. refine); needs --control.
    reference: str | None = None

    def validate(self) -> None:
        if not self.results:
            raise Refusal(
                "--results lists no results JSON: give '[<name>.json,...]' written by `experiment`."
            )
        if (self.control is None) != (self.reference is None):
            raise Refusal(
                "--control and --reference go together: --first's effect over --reference as a fraction "
                "of --control's (e.g. --control=more_demos --reference=refine)."
            )
        missing = [r for r in self.results if not Path(r).is_file()]
        if missing:
            raise Refusal(f"--results: no such file {missing[0]} (a results JSON `experiment` wrote).")
