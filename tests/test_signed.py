"""Nothing the project reads back runs code: the only files it unpickles (SB3's) are signed by this machine's runs
and checked before they are read, and no other reader in the tree unpickles."""

import json
import pickle
import re
from pathlib import Path

import pytest

from vins_lerobot.signed import MANIFEST, UnsignedFile, check_signed, sign

ROOT = Path(__file__).resolve().parents[1]


class Payload:
    """Unpickling this creates a marker file: what a planted checkpoint would run."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


@pytest.fixture(autouse=True)
def own_key(tmp_path, monkeypatch):
    monkeypatch.setenv("VINS_LEROBOT_KEY", str(tmp_path / "key" / "signing.key"))


def test_a_signed_folder_is_read_and_any_change_to_it_is_refused(tmp_path):
    folder = tmp_path / "ck"
    folder.mkdir()
    (folder / "a.pkl").write_bytes(b"abc")
    (folder / "b.pkl").write_bytes(b"def")
    sign(folder, ["a.pkl", "b.pkl"])
    check_signed(folder, ["a.pkl", "b.pkl"])
    assert (tmp_path / "key" / "signing.key").stat().st_mode & 0o077 == 0  # the key is the user's alone
    (folder / "b.pkl").write_bytes(b"deF")
    with pytest.raises(UnsignedFile, match="b.pkl does not carry the signature"):
        check_signed(folder, ["a.pkl", "b.pkl"])
    (folder / "b.pkl").unlink()
    with pytest.raises(UnsignedFile, match="b.pkl"):
        check_signed(folder, ["a.pkl", "b.pkl"])


def test_a_planted_baseline_checkpoint_is_refused_before_anything_is_unpickled(tmp_path, monkeypatch):
    import hashlib

    from vins_lerobot.envs.fetch import get_task
    from vins_lerobot.rl.baselines import CHECKPOINT, PICKLED, BaselineConfig, load_checkpoint

    marker = tmp_path / "PWNED"
    folder = tmp_path / "run" / CHECKPOINT
    folder.mkdir(parents=True)
    (folder / "curve.json").write_text(json.dumps([{"env_steps": 0}]))
    for name in PICKLED:
        (folder / name).write_bytes(pickle.dumps(Payload(marker)))
    # a manifest of plain SHA-256s (anyone can write one) is no signature
    (folder / MANIFEST).write_text(json.dumps({n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in PICKLED}))
    with pytest.raises(UnsignedFile, match="model.zip does not carry the signature"):
        load_checkpoint(get_task("push"), BaselineConfig("sac_her"), tmp_path / "run")
    assert not marker.exists()
    pickle.loads((folder / "model.zip").read_bytes())  # the payload is real: unpickled, it runs
    assert marker.exists()


def test_no_reader_in_the_tree_unpickles_without_the_signature_check():
    unpicklers = re.compile(r"pickle\.loads?\(|cloudpickle|load_from_zip_file\(|load_replay_buffer\(|\.load\(\s*\S*"
                            r"(?:zip|pkl)|allow_pickle\s*=\s*True|torch\.load\((?![^)]*weights_only=True)")
    found = {}
    for path in [*ROOT.glob("vins_lerobot/**/*.py"), *ROOT.glob("pipelines/*.py"), *ROOT.glob("lerobot_policy_vins/*.py"),
                 *ROOT.glob("benchmarks/*.py")]:
        for line in path.read_text().splitlines():
            if unpicklers.search(line) and not line.lstrip().startswith("#"):
                found.setdefault(str(path.relative_to(ROOT)), []).append(line.strip())
    assert set(found) == {"vins_lerobot/rl/baselines.py"}, found
    source = (ROOT / "vins_lerobot/rl/baselines.py").read_text()
    load = source[source.index("def load_checkpoint"):source.index("def run_baseline")]
    assert load.index("check_signed(folder, PICKLED)") < min(load.index("load_from_zip_file("),
                                                             load.index("load_replay_buffer("))
