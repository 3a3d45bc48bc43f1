import json

import numpy as np
import pytest

from lerobot_resample.datasets.journal import RECORD_KEY, RolloutJournal
from lerobot_resample.errors import Refusal

FEATURES = {"action": {"dtype": "float32", "shape": (4,)}, "next.done": {"dtype": "bool", "shape": (1,)}}


def episode(length: int) -> dict[str, np.ndarray]:
    return {"action": np.ones((length, 4), np.float32), "next.done": np.zeros((length, 1), bool)}


@pytest.fixture
def journal(tmp_path) -> RolloutJournal:
    """Two finished rollouts on record: one kept episode of 5 frames, then none."""
    journal = RolloutJournal(tmp_path / ".out.work")
    journal.open({"n_episodes": 4})
    journal.write(0, {"triggers": 1, "episodes": [{"length": 5}]}, [episode(5)])
    journal.write(1, {"triggers": 0, "episodes": []}, [])
    return journal


def rewrite(journal: RolloutJournal, record: dict, arrays: dict) -> None:
    np.savez(
        journal.dir / "rollout_000000.npz",
        **arrays,
        **{RECORD_KEY: np.frombuffer(json.dumps(record).encode(), np.uint8)},
    )


def test_a_journal_as_written_verifies_and_reads_back(journal):
    journal.verify(FEATURES)
    assert journal.finished() == [0, 1] and journal.episodes(0)[0]["action"].shape == (5, 4)


@pytest.mark.parametrize(
    "damage, problem",
    [
        ("truncated", "is unreadable (BadZipFile"),
        (
            "short episode",
            "is altered (episode 0's action: float32 (4, 4), the record says 5 frames of 4 values)",
        ),
        ("missing feature", "is missing episode 0's next.done"),
        ("counts", "is altered (its counts of kept episodes disagree)"),
        ("object array", "is unreadable (ValueError: Object arrays cannot be loaded when allow_pickle=False"),
    ],
)
def test_a_damaged_or_altered_record_is_refused_naming_the_file_and_the_fix(
    journal, damage, problem, tmp_path
):
    file = journal.dir / "rollout_000000.npz"
    record = {"triggers": 1, "episodes": [{"length": 5}], "n_episodes": 1}
    if damage == "truncated":
        file.write_bytes(file.read_bytes()[:100])
    elif damage == "short episode":
        rewrite(
            journal, record, {"0/action": np.ones((4, 4), np.float32), "0/next.done": np.zeros((4, 1), bool)}
        )
    elif damage == "missing feature":
        rewrite(journal, record, {"0/action": np.ones((5, 4), np.float32)})
    elif damage == "counts":
        rewrite(journal, {**record, "n_episodes": 2}, {f"0/{k}": v for k, v in episode(5).items()})
    else:  # np.load with pickles allowed would run the pickle's code: it must never be unpickled
        marker = tmp_path / "ran"
        hostile = np.empty(1, object)
        hostile[0] = Runs(marker)
        np.savez(
            file, **{"0/action": hostile, RECORD_KEY: np.frombuffer(json.dumps(record).encode(), np.uint8)}
        )
    with pytest.raises(Refusal) as refused:
        journal.verify(FEATURES)
    assert str(refused.value).startswith(
        f"{file}: the interrupted run's record of source rollout 0 {problem}"
    )
    assert str(refused.value).endswith(
        "Pass --overwrite=true to start over (its finished rollouts run again)."
    )
    if damage == "object array":
        assert not marker.exists()


class Runs:
    """An object whose unpickling creates a marker file."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))
