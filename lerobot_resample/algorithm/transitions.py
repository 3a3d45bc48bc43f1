"""Demo transitions (s_t, a_{t:t+L}, s_{t+L}) as index arithmetic over a dataset's frames.

LeRobot's delta-timestamp reads cost milliseconds per item; the critic instead holds the demo
columns in memory and turns a batch of global frame indices into transitions with these
functions. Frames are ordered by global `index`, episodes contiguous.
"""

import numpy as np
import torch

from ..errors import Refusal


def episode_last_frame(episode_index: np.ndarray) -> np.ndarray:
    """For every frame, the global index of the last frame of its episode."""
    return np.searchsorted(episode_index, episode_index, side="right") - 1


def chunk_indices(episode_index: np.ndarray, length: int) -> np.ndarray:
    """(N, L) frame indices of a_{t:t+L}; past its episode's end a chunk repeats the last action
    (LeRobot's padding of action chunks)."""
    idx = np.arange(len(episode_index))[:, None] + np.arange(length)
    return np.minimum(idx, episode_last_frame(episode_index)[:, None])


def next_indices(episode_index: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Index of s_{t+L} and whether the transition is terminal (s_{t+L} lies past the end of
    the demo, i.e. the chunk reached success). Terminal frames point at themselves."""
    idx = np.arange(len(episode_index))
    nxt = idx + length
    terminal = nxt > episode_last_frame(episode_index)
    return np.where(terminal, idx, nxt), terminal


class DemoTransitions:
    """Every frame's transition of one dataset, looked up by global frame index."""

    def __init__(
        self,
        observation: dict[str, torch.Tensor],
        action: torch.Tensor,
        episode_index: torch.Tensor,
        chunk_length: int,
    ):
        episodes = episode_index.numpy()
        if (np.diff(episodes) < 0).any():
            raise Refusal("demo frames must be ordered by index with contiguous episodes")
        self.observation = observation
        self.actions = action[torch.from_numpy(chunk_indices(episodes, chunk_length))]  # (N, L, A)
        nxt, terminal = next_indices(episodes, chunk_length)
        self.next_index = torch.from_numpy(nxt)
        self.terminal = torch.from_numpy(terminal)

    def __len__(self) -> int:
        return len(self.next_index)

    def state(self, index: torch.Tensor, keys: list[str]) -> dict[str, torch.Tensor]:
        return {k: self.observation[k][index] for k in keys}
