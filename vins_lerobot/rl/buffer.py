"""A replay buffer of preallocated tensors, in the policy's normalised units."""

from __future__ import annotations

from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

FIELDS = ("s", "s_next", "g", "a", "a_label", "r", "terminal", "imitate")


class ReplayBuffer:
    """Transitions (s, a, r, s', terminal) with the goal g; appended in blocks, sampled uniformly.
    `imitate` marks the transitions the BC prior may learn from (the demonstrations, the agent's successes),
    `a_label` the action it learns there: the expert's label on a demonstration, where `a` (what M needs) is
    the executed, possibly noisy one; the executed action on the agent's own episodes."""

    def __init__(self, capacity: int, state_dim: int, goal_dim: int, action_dim: int):
        self.capacity, self.size = capacity, 0
        self.data = {
            "s": torch.zeros(capacity, state_dim), "s_next": torch.zeros(capacity, state_dim),
            "g": torch.zeros(capacity, goal_dim), "a": torch.zeros(capacity, action_dim),
            "a_label": torch.zeros(capacity, action_dim),
            "r": torch.zeros(capacity), "terminal": torch.zeros(capacity, dtype=torch.bool),
            "imitate": torch.zeros(capacity, dtype=torch.bool),
        }

    def add(self, **block: torch.Tensor) -> None:
        n = len(block["s"])
        block.setdefault("imitate", torch.zeros(n, dtype=torch.bool))  # unmarked: not for self-imitation
        block.setdefault("a_label", block["a"])  # the agent's own episodes: pi_BC would learn what was executed
        if self.size + n > self.capacity:
            raise ValueError(f"replay buffer full: {self.size} + {n} > capacity {self.capacity}")
        for key in FIELDS:
            self.data[key][self.size:self.size + n] = block[key].reshape(self.data[key][:n].shape)
        self.size += n

    def sample(self, batch_size: int, end: int | None = None, among: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """A uniform minibatch from the first `end` transitions (default: all of them), or from the indices
        `among`, with their indices."""
        if among is not None:
            idx = among[torch.randint(len(among), (batch_size,))]
        else:
            idx = torch.randint(self.size if end is None else min(end, self.size), (batch_size,))
        return {**{k: v[idx] for k, v in self.data.items()}, "index": idx}

    def imitation_indices(self) -> torch.Tensor:
        """The indices of the transitions marked `imitate`."""
        return self.data["imitate"][:self.size].nonzero().squeeze(-1)

    def save(self, path: Path) -> None:
        save_file({k: v[:self.size].contiguous() for k, v in self.data.items()}, str(path))

    @classmethod
    def load(cls, path: Path, extra_capacity: int) -> "ReplayBuffer":
        """The saved transitions, with room for `extra_capacity` more."""
        stored = load_file(str(path))
        capacity = len(stored["s"]) + extra_capacity
        buf = cls(capacity, stored["s"].shape[1], stored["g"].shape[1], stored["a"].shape[1])
        buf.add(**stored)
        return buf
