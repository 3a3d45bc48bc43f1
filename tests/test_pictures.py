from pathlib import Path

import matplotlib.image
import numpy as np

from lerobot_resample.evaluation.pictures import KEPT, SUCCESS, draw_branches, draw_success_strip


def pixels_of(path: Path, color: str) -> int:
    """How many pixels of the PNG at `path` are `color` (within rounding)."""
    image = matplotlib.image.imread(path)[..., :3]
    rgb = np.array([int(color[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    return int((np.abs(image - rgb).max(axis=-1) < 0.02).sum())


def assert_picture(path: Path) -> None:
    """A PNG of a real size that is not one flat colour."""
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] >= 100 and image.shape[1] >= 300, image.shape
    assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 20


def strip_info(successes: list[bool]) -> dict:
    return {"per_episode": [{"seed": 1000 + i, "success": s, "steps": 60} for i, s in enumerate(successes)]}


def test_the_success_strip_has_a_green_cell_per_success_and_none_without(tmp_path):
    some = draw_success_strip(strip_info([True, False, True, True] + [False] * 16), tmp_path / "some.png")
    none = draw_success_strip(strip_info([False] * 20), tmp_path / "none.png")
    assert_picture(some) and assert_picture(none)
    assert pixels_of(some, SUCCESS) > 3 * 100  # three cells and more of success green
    assert pixels_of(none, SUCCESS) == 0  # negative control


def branch_record(kept_from: list[tuple[int, int | None]]) -> dict:
    return {
        "rollouts": [{"seed": 100 + i, "steps": 60 + 5 * i, "success": i % 2 == 0} for i in range(4)],
        "scored_triggers": [{"rollout": r, "step": s} for r in range(4) for s in (10, 30)],
        "episodes": [{"rollout": r, "trigger_step": s} for r, s in kept_from],
        "summary": {"strategy": "resample", "kept": len(kept_from), "triggers": 8},
    }


def test_the_branch_picture_marks_every_kept_branch_where_it_was_taken(tmp_path):
    kept = draw_branches(branch_record([(0, 10), (2, 30), (3, 10)]), tmp_path / "kept.png")
    nothing = draw_branches(branch_record([]), tmp_path / "nothing.png")
    assert_picture(kept) and assert_picture(nothing)
    assert pixels_of(kept, KEPT) > 3 * 30
    assert pixels_of(nothing, KEPT) == 0  # negative control: no dot without a kept branch
    whole = draw_branches(branch_record([(1, None)]), tmp_path / "naive.png")  # a naive rollout kept whole
    assert pixels_of(whole, KEPT) > 100
