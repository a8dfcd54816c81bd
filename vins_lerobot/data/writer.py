"""Writing episodes into a LeRobot v3.0 dataset, in bulk, atomically.

Stock `LeRobotDataset.save_episode()` costs ~50 ms an episode here (a `datasets.map` over every row to
embed images, even with no image feature, then rewriting info.json and stats.json), as much as simulating
the episode. Without image or video features we write batches of episodes with LeRobot's own pieces
(its HF features, `compute_episode_stats`, `aggregate_stats`, the same parquet writer settings and
metadata columns); with a video feature we use the stock path, where encoding dominates anyway.
Everything is written into a hidden folder beside the target and renamed into place at the end.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import warnings
from pathlib import Path

import numpy as np

from vins_lerobot.atomic import PARTIAL_TAG, replace_folder, sibling
from vins_lerobot.data.rollout import Episode


@contextlib.contextmanager
def _native_stderr_held():
    """Hold back what native code (the AV1 encoder, FFmpeg's muxer) prints, unless the block fails."""
    import sys
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as held:
        os.dup2(held.fileno(), 2)
        try:
            yield
        except BaseException:
            os.dup2(saved, 2)
            held.seek(0)
            sys.stderr.write(held.read().decode(errors="replace"))
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)


class EpisodeWriter:
    """Collects episodes and writes them as a LeRobot dataset at `root` on `commit()`.

    Until `commit()`, nothing exists at `root`; `abort()` (or an exception inside `with`) removes the
    temporary folder. `overwrite=False` refuses an existing `root` before anything is written. The caller holds
    `locks.exclusive(root)`: one writer a dataset.
    """

    def __init__(
        self,
        root: Path,
        repo_id: str,
        features: dict,
        fps: int,
        task_text: str,
        overwrite: bool = False,
        flush_every: int = 100,
        robot_type: str | None = None,
    ):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        self.root = Path(root)
        if self.root.exists() and not overwrite:
            raise FileExistsError(f"{self.root} already exists; pass --overwrite to replace it")
        self.root.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = sibling(self.root, f"{PARTIAL_TAG}{os.getpid()}")
        self.overwrite = overwrite
        self.task_text = task_text
        self.flush_every = flush_every
        self.has_video = any(ft["dtype"] in ("video", "image") for ft in features.values())
        try:
            self.dataset = LeRobotDataset.create(
                repo_id, fps, features, root=self.tmp, use_videos=self.has_video, robot_type=robot_type
            )
        except BaseException:  # interrupted before the `with` block that would clean up
            shutil.rmtree(self.tmp, ignore_errors=True)
            raise
        self._pending: list[Episode] = []
        self._parquet_writer = None
        self._episode_rows: list[dict] = []
        self._episode_stats: list[dict] = []
        self._total_frames = 0
        self.num_episodes = 0

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def add(self, episode: Episode) -> None:
        if self.has_video:
            self._save_stock(episode)
        else:
            self._pending.append(episode)
            if len(self._pending) >= self.flush_every:
                self._flush()
        self.num_episodes += 1

    def commit(self, extra_info: dict | None = None) -> Path:
        """Finish every file, record `extra_info` in meta/info.json, and move the dataset into place."""
        from lerobot.datasets.utils import load_info, write_info

        if self.num_episodes == 0:
            raise ValueError("no episode to write")
        if self.has_video:
            self.dataset.finalize()
        else:
            self._flush()
            self._finish_bulk()
        if extra_info:
            info = load_info(self.tmp)
            info.update(extra_info)
            write_info(info, self.tmp)
        if self.root.exists() and not self.overwrite:
            raise FileExistsError(f"{self.root} appeared while this run wrote; it is kept, and this run's dataset"
                                  " discarded")
        replace_folder(self.tmp, self.root)
        return self.root

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            if self._parquet_writer is not None:
                self._parquet_writer.close()
        shutil.rmtree(self.tmp, ignore_errors=True)

    # The stock path: one `add_frame` per step, one `save_episode` per episode.
    def _save_stock(self, episode: Episode) -> None:
        import datasets

        datasets.disable_progress_bars()  # a "Map" bar per episode otherwise
        for t in range(episode.length):
            frame = {k: v[t] for k, v in episode.frames.items()}
            frame["task"] = self.task_text
            self.dataset.add_frame(frame)
        with _native_stderr_held():
            self.dataset.save_episode()

    # The bulk path: what `save_episode` writes, for many episodes at a time.
    def _flush(self) -> None:
        import pyarrow.parquet as pq
        from lerobot.datasets.compute_stats import compute_episode_stats
        from lerobot.datasets.utils import DEFAULT_DATA_PATH, flatten_dict

        import datasets

        if not self._pending:
            return
        meta = self.dataset.meta
        if meta.tasks is None:
            meta.save_episode_tasks([self.task_text])
        task_index = meta.get_task_index(self.task_text)
        fps = meta.fps
        features = self.dataset.features
        columns: dict[str, list[np.ndarray]] = {k: [] for k in self.dataset.hf_features}
        for episode in self._pending:
            episode_index = len(self._episode_rows)
            n = episode.length
            buffer = dict(episode.frames)
            buffer["timestamp"] = np.arange(n) / fps
            buffer["frame_index"] = np.arange(n)
            buffer["episode_index"] = np.full(n, episode_index)
            buffer["index"] = np.arange(self._total_frames, self._total_frames + n)
            buffer["task_index"] = np.full(n, task_index)
            with warnings.catch_warnings():  # np.histogram on bool features (next.done) warns; stats are right
                warnings.simplefilter("ignore", RuntimeWarning)
                stats = compute_episode_stats(buffer, features)
            row = {
                "episode_index": episode_index,
                "tasks": [self.task_text],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": self._total_frames,
                "dataset_to_index": self._total_frames + n,
            }
            row.update(flatten_dict({"stats": stats}))
            row["meta/episodes/chunk_index"] = 0
            row["meta/episodes/file_index"] = 0
            self._episode_rows.append(row)
            self._episode_stats.append(stats)
            self._total_frames += n
            for key in columns:
                columns[key].append(buffer[key])
        # (1,)-shaped features are scalar columns: flatten them, as datasets would element by element.
        table_dict = {k: np.concatenate(v).reshape(-1) if tuple(features[k]["shape"]) == (1,) else np.concatenate(v)
                      for k, v in columns.items()}
        table = datasets.Dataset.from_dict(table_dict, features=self.dataset.hf_features, split="train")
        table = table.with_format("arrow")[:]
        if self._parquet_writer is None:
            path = self.tmp / DEFAULT_DATA_PATH.format(chunk_index=0, file_index=0)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._parquet_writer = pq.ParquetWriter(path, schema=table.schema, compression="snappy", use_dictionary=True)
        self._parquet_writer.write_table(table)
        self._pending.clear()

    def _finish_bulk(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq
        from lerobot.datasets.compute_stats import aggregate_stats
        from lerobot.datasets.utils import (
            DEFAULT_EPISODES_PATH,
            write_info,
            write_stats,
        )

        self._parquet_writer.close()
        self._parquet_writer = None
        columns = {key: [] for key in self._episode_rows[0]}
        for row in self._episode_rows:
            for key, value in row.items():
                columns[key].append(value.tolist() if isinstance(value, np.ndarray) else value)
        path = self.tmp / DEFAULT_EPISODES_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pydict(columns), path, compression="snappy", use_dictionary=True)
        meta = self.dataset.meta
        meta.info["total_episodes"] = len(self._episode_rows)
        meta.info["total_frames"] = self._total_frames
        meta.info["total_tasks"] = len(meta.tasks)
        meta.info["splits"] = {"train": f"0:{len(self._episode_rows)}"}
        write_info(meta.info, self.tmp)
        write_stats(aggregate_stats(self._episode_stats), self.tmp)
