"""Write to a hidden sibling, then rename: a reader never sees a half-written file or folder."""

import pytest

from vins_lerobot.atomic import write_text, writing


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_partial(tmp_path):
    target = tmp_path / "summary.json"
    write_text(target, "old")
    with pytest.raises(RuntimeError), writing(target) as partial:
        partial.write_text("half")
        raise RuntimeError("killed mid-write")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_folder_is_replaced_whole(tmp_path):
    target = tmp_path / "020000"
    (target / "old").mkdir(parents=True)
    with writing(target) as partial:
        (partial / "pretrained_model").mkdir(parents=True)
        (partial / "pretrained_model" / "model.safetensors").write_bytes(b"w")
    assert [p.name for p in target.iterdir()] == ["pretrained_model"]
    assert [p.name for p in tmp_path.iterdir()] == ["020000"]
