"""Is a local LeRobot dataset complete? LeRobot fetches whatever is missing from the Hugging Face Hub, so every
stage checks first and names the missing file instead (a local path never reaches the network)."""

from __future__ import annotations

import json
from pathlib import Path

from vins_lerobot.disk import name_too_long
from vins_lerobot.locks import Busy, taken_over

REQUIRED_META = ("meta/info.json", "meta/stats.json", "meta/tasks.parquet")


class IncompleteDatasetError(ValueError):
    """A local dataset folder lacks a file LeRobot would otherwise download."""


def missing_dataset_files(root: Path) -> list[str]:
    """The files of the dataset at `root` that are not there (relative paths), from its own metadata."""
    import pyarrow.parquet as pq

    root = Path(root)
    missing = [name for name in REQUIRED_META if not (root / name).is_file()]
    if "meta/info.json" in missing:
        return missing
    info = dataset_info(root)
    episodes = sorted((root / "meta/episodes").glob("chunk-*/file-*.parquet"))
    if not episodes:
        return missing + ["meta/episodes/chunk-000/file-000.parquet"]
    video_keys = [k for k, ft in info.get("features", {}).items() if ft.get("dtype") == "video"]
    expected = set()
    for path in episodes:
        try:
            table = pq.read_table(path).to_pydict()
        except Exception as e:  # a truncated or corrupt parquet file
            raise IncompleteDatasetError(f"{path} is not a readable parquet file ({e.__class__.__name__}); remake"
                                         " the dataset with pipelines/make_demos.py") from None
        for chunk, file in zip(table["data/chunk_index"], table["data/file_index"], strict=True):
            expected.add(info["data_path"].format(chunk_index=chunk, file_index=file))
        for key in video_keys:
            for chunk, file in zip(table[f"videos/{key}/chunk_index"], table[f"videos/{key}/file_index"], strict=True):
                expected.add(info["video_path"].format(video_key=key, chunk_index=chunk, file_index=file))
    for name in sorted(n for n in expected if n.endswith(".parquet") and (root / n).is_file()):
        try:
            pq.ParquetFile(root / name)  # reads the footer only: a truncated file has none
        except Exception as e:
            raise IncompleteDatasetError(f"{root / name} is not a readable parquet file ({e.__class__.__name__});"
                                         " remake the dataset with pipelines/make_demos.py") from None
    return missing + sorted(name for name in expected if not (root / name).is_file())


def dataset_info(root: Path) -> dict:
    """A local dataset's meta/info.json, or an error naming the file (missing, or not JSON)."""
    path = Path(root) / "meta/info.json"
    if not path.is_file():
        raise IncompleteDatasetError(f"{root} is not a LeRobot dataset (it has no meta/info.json); make one with"
                                     " pipelines/make_demos.py")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:  # not JSON, not UTF-8, unreadable
        raise IncompleteDatasetError(f"{path} is not readable JSON ({e}); remake the dataset with"
                                     " pipelines/make_demos.py") from None


def dataset_fingerprint(root: Path) -> str | None:
    """What tells one dataset's content from another's wherever it lies: its features (names, shapes, dtypes) and
    meta/stats.json, not the paths or package versions its info.json records (None: neither file is there)."""
    import hashlib

    root = Path(root)
    info, stats = root / "meta" / "info.json", root / "meta" / "stats.json"
    if not info.is_file() and not stats.is_file():
        return None
    features = json.loads(info.read_text()).get("features", {}) if info.is_file() else {}
    # Sorted: LeRobot writes stats.json's keys in an order that changes from one process to the next.
    content = json.dumps([features, json.loads(stats.read_text()) if stats.is_file() else None], sort_keys=True)
    return FINGERPRINT_SCHEME + hashlib.sha256(content.encode()).hexdigest()


# Marks today's fingerprints: one without it hashed stats.json's bytes, whose key order varies, so it decides nothing.
FINGERPRINT_SCHEME = "sorted-sha256:"


def dataset_env_id(root: Path) -> str | None:
    """The Fetch task a dataset made by make_demos holds (its provenance record), or None for another dataset."""
    from vins_lerobot.data.demos import PROVENANCE_KEY

    return dataset_info(root).get(PROVENANCE_KEY, {}).get("env_id")


def require_complete_dataset(root: Path | None, flag: str = "--dataset.root") -> Path:
    """`root` if it is a complete local LeRobot dataset; otherwise one error naming what is missing."""
    if root is None:
        raise IncompleteDatasetError(f"{flag} is required: the path of a dataset made by pipelines/make_demos.py")
    root = Path(root)
    if not root.exists() and not name_too_long(root) and root.parent.is_dir():  # make_demos killed mid-commit?
        try:
            with taken_over(root, flag):
                pass
        except Busy as e:
            raise IncompleteDatasetError(f"{flag}={root}: {e}") from None
    if not root.exists():
        raise IncompleteDatasetError(f"{flag}={root} is not a LeRobot dataset (it does not exist); make one with"
                                     " pipelines/make_demos.py")
    missing = missing_dataset_files(root)
    if missing and missing[0] == "meta/info.json":
        raise IncompleteDatasetError(f"{flag}={root} is not a LeRobot dataset (it has no meta/info.json); make one"
                                     " with pipelines/make_demos.py")
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise IncompleteDatasetError(f"{flag}={root} is not a complete LeRobot dataset ({missing[0]} is missing{more});"
                                     " remake it with pipelines/make_demos.py")
    check_data_files(root)
    return root


def check_data_files(root: Path) -> None:
    """The data parquet files agree with meta/info.json: every file reads, the frames add up to total_frames, and
    each vector feature has the shape info.json gives it (read by pyarrow, before LeRobot's `datasets` cache)."""
    import pyarrow.parquet as pq

    info = dataset_info(root)
    vectors = {k: ft["shape"][0] for k, ft in info.get("features", {}).items()
               if ft.get("dtype") in ("float32", "float64") and len(ft.get("shape", ())) == 1}
    fix = "remake the dataset with pipelines/make_demos.py (or restore the file)"
    rows = 0
    for path in sorted((Path(root) / "data").glob("*/*.parquet")):
        try:
            table = pq.read_table(path)
        except Exception as e:  # a damaged body behind an intact footer, or a damaged footer
            reason = " ".join(str(e).split())[:200]
            raise IncompleteDatasetError(f"{path} cannot be read ({e.__class__.__name__}: {reason}); {fix}") from None
        rows += table.num_rows
        for key in [k for k in table.column_names if k in vectors]:
            column = table.column(key).combine_chunks()
            lengths = set(column.value_lengths().to_pylist()) if hasattr(column, "value_lengths") else {1}
            if table.num_rows and lengths != {vectors[key]}:
                raise IncompleteDatasetError(f"{key} has {'/'.join(map(str, sorted(lengths)))} values a frame in {path}"
                                             f" but meta/info.json gives it shape [{vectors[key]}]; {fix}")
    if "total_frames" in info and rows != info["total_frames"]:
        raise IncompleteDatasetError(f"the data files of {root} hold {rows} frames but meta/info.json says"
                                     f" total_frames {info['total_frames']}; {fix}")
