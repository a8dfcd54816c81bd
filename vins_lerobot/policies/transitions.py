"""Every frame of a training dataset by its `index`: what a value-learning policy needs beyond the frame itself
(the next state, r_t, done, the return-to-go G(s_t), the executed action).

LeRobot's loader would stack (s, s') and a window of rewards into every item, and each stacked key costs about
2 ms an item, 10-30x an unstacked frame. Instead the policy reads the dataset's columns once when it is built for
training (LeRobot's `make_policy` hands it `dataset_meta`) and looks the rest up by the batch's `index`, so stock
`lerobot-train` and `pipelines/train.py` feed the same losses at the cost of loading one frame. The table lives in
non-persistent buffers: a checkpoint does not grow with the dataset, and acting needs none of it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

INDEX = "index"
ACTION = "action"
EPISODE_INDEX = "episode_index"
REWARD = "next.reward"
DONE = "next.done"
SUCCESS = "next.success"
# What the env executed (the label plus injected noise) where the dataset records it; it drives s'.
EXECUTED_ACTION = "executed_action"
# r_t: "success" is the paper's -1 per step until success, from next.success (a dataset without it counts each
# demonstration's last frame as its success); "dataset" is the dataset's own next.reward.
REWARD_SOURCES = ("success", "dataset")


def return_to_go(reward: Tensor, episode_index: Tensor, gamma: float) -> Tensor:
    """G_t = sum_k gamma^k r_{t+k} over the rest of t's episode, for frames in episode order: (N,) -> (N,)."""
    reward = reward.reshape(-1).double().numpy()
    episode = np.asarray(episode_index).reshape(-1)
    out = np.zeros_like(reward)
    running = 0.0
    for i in range(len(reward) - 1, -1, -1):
        if i == len(reward) - 1 or episode[i + 1] != episode[i]:
            running = 0.0
        running = reward[i] + gamma * running
        out[i] = running
    return torch.from_numpy(out).float()


def read_columns(root: Path, keys: list[str]) -> dict[str, np.ndarray]:
    """The named columns of every data file of a LeRobot v3 dataset, in frame order: (N,) or (N, d) arrays."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    paths = sorted((Path(root) / "data").glob("*/*.parquet"))
    if not paths:
        raise ValueError(f"{root} has no data files (data/chunk-*/file-*.parquet); is it a LeRobot v3 dataset?")
    table = pa.concat_tables([pq.read_table(p, columns=keys) for p in paths])
    out = {}
    for key in keys:
        column = table.column(key).combine_chunks()
        if pa.types.is_list(column.type) or pa.types.is_fixed_size_list(column.type):
            values = column.flatten().to_numpy(zero_copy_only=False)
            out[key] = values.reshape(len(column), -1)
        else:
            out[key] = column.to_numpy(zero_copy_only=False)
    order = np.argsort(out[INDEX], kind="stable")
    return {k: v[order] for k, v in out.items()}


def frame_rewards(columns: dict[str, np.ndarray], source: str) -> Tensor:
    """r_t of every frame from the dataset's columns (see REWARD_SOURCES)."""
    if source == "dataset":
        return torch.as_tensor(columns[REWARD].reshape(-1), dtype=torch.float32)
    if SUCCESS in columns:
        success = columns[SUCCESS].reshape(-1).astype(bool)
    else:
        episode = columns[EPISODE_INDEX]
        success = np.append(episode[1:] != episode[:-1], True)
    return torch.as_tensor(success, dtype=torch.float32) - 1.0


class DatasetTransitions(nn.Module):
    """The training dataset's frames by `index`: the normalised state (its features concatenated) and goal, the
    next frame, r_t, done, G(s_t), and the action label and executed action in the action's normalised units."""

    def __init__(self, root: Path, state_keys: list[str], goal_key: str | None, normalize: Callable[[dict], dict],
                 gamma: float, reward: str = "success"):
        super().__init__()
        import pyarrow.parquet as pq

        names = set(pq.read_schema(sorted((Path(root) / "data").glob("*/*.parquet"))[0]).names)
        optional = [k for k in (ACTION, REWARD, DONE, SUCCESS, EXECUTED_ACTION) if k in names]
        observation_keys = [*state_keys, *([goal_key] if goal_key else [])]
        columns = read_columns(root, [INDEX, EPISODE_INDEX, *observation_keys, *optional])
        index = torch.as_tensor(columns[INDEX], dtype=torch.long)
        episode = torch.as_tensor(columns[EPISODE_INDEX], dtype=torch.long)
        n = len(index)
        last = torch.cat([episode[1:] != episode[:-1], torch.tensor([True])])  # each episode's last frame
        row_of_index = torch.full((int(index.max()) + 1,), -1, dtype=torch.long)
        row_of_index[index] = torch.arange(n)
        raw = {k: torch.as_tensor(columns[k], dtype=torch.float32).reshape(n, -1) for k in observation_keys}
        for key in [*observation_keys, *(k for k in (ACTION, EXECUTED_ACTION, REWARD) if k in columns)]:
            values = raw[key] if key in raw else torch.as_tensor(columns[key], dtype=torch.float32)
            bad = ~torch.isfinite(values.reshape(n, -1)).all(dim=1)
            if bad.any():
                raise ValueError(f"the dataset's {key} holds NaN or inf (frame index {int(index[bad][0])}, and"
                                 f" {int(bad.sum()) - 1} more): fix or drop those frames before training")
        normalised = normalize(dict(raw))
        self.register_buffer("state", torch.cat([normalised[k].reshape(n, -1).float() for k in state_keys], dim=-1),
                             persistent=False)
        goal = normalised[goal_key].reshape(n, -1).float() if goal_key else torch.zeros(n, 0)
        self.register_buffer("goal", goal, persistent=False)
        self.register_buffer("row_of_index", row_of_index, persistent=False)
        self.register_buffer("episode", episode, persistent=False)
        self.register_buffer("next_row", torch.where(last, torch.arange(n), torch.arange(n) + 1), persistent=False)
        self.register_buffer("real_next", ~last, persistent=False)
        done = torch.as_tensor(columns[DONE].reshape(-1), dtype=torch.bool) if DONE in columns else last
        self.register_buffer("done", done, persistent=False)
        r = frame_rewards(columns, reward)
        self.register_buffer("reward", r, persistent=False)
        self.register_buffer("mc_return", return_to_go(r, episode, gamma), persistent=False)
        for key in (ACTION, EXECUTED_ACTION):  # the label and what was executed, both in the action's units
            value = columns.get(key)
            if value is not None:  # the processors need an observation beside the action
                value = normalize({**raw, ACTION: torch.as_tensor(value, dtype=torch.float32).reshape(n, -1)})[ACTION]
                value = value.reshape(n, -1).float()
            self.register_buffer(key, value, persistent=False)
        self.episode_lengths = torch.bincount(episode - episode.min()).tolist()

    def __len__(self) -> int:
        return len(self.reward)

    def rows(self, index: Tensor) -> Tensor:
        """The table rows of a batch's frame indices; a frame the table does not hold is an error."""
        index = index.reshape(-1).long()
        rows = self.row_of_index[index.clamp(0, len(self.row_of_index) - 1)]
        if (rows < 0).any() or (index >= len(self.row_of_index)).any() or (index < 0).any():
            raise ValueError("the batch holds frames of another dataset than the one the policy was built on: build it"
                             " with that dataset's metadata (make_policy(cfg, ds_meta=...))")
        return rows

    def check_normalised(self, state: Tensor, rows: Tensor) -> None:
        """The batch's frame must be the table's, normalised alike; otherwise s and s' would be on two scales."""
        expected = self.state[rows]
        if state.shape != expected.shape or not torch.allclose(state, expected, rtol=1e-4, atol=1e-4):
            raise ValueError("the batch's state is not the dataset's frame normalised by this policy's dataset stats:"
                             " train on the dataset the policy was built on, with its own preprocessor")
