"""A configuration too large for this machine is refused before anything is built, naming what it needs and what
there is; the defaults and sizes well beyond them are not."""

import re
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from vins_lerobot.memory import available_bytes

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("policy_type, fields, message", [
    ("vins", {"n_candidates": 100_000_000}, "a search of n_candidates=100000000 (hidden_dim=256) needs about"),
    ("vins", {"hidden_dim": 1_000_000_000}, "a vins policy of hidden_dim=1000000000 and n_hidden_layers=2 needs"),
    ("vins", {"n_hidden_layers": 100_000}, "a vins policy of hidden_dim=256 and n_hidden_layers=100000 needs"),
    ("bc", {"hidden_dim": 1_000_000_000}, "a bc policy of hidden_dim=1000000000"),
    ("iql", {"hidden_dim": 1_000_000_000}, "an iql policy of hidden_dim=1000000000"),
])
def test_a_configuration_too_large_for_this_machine_is_refused_naming_both_sizes(policy_type, fields, message):
    from lerobot.configs.policies import PreTrainedConfig

    import vins_lerobot.policies  # noqa: F401

    with pytest.raises(ValueError, match=f"^{re.escape(message)}.* GiB, more than the .* GiB this machine has available: lower"):
        PreTrainedConfig.get_choice_class(policy_type)(**fields)
    PreTrainedConfig.get_choice_class(policy_type)()
    PreTrainedConfig.get_choice_class(policy_type)(hidden_dim=1024, n_hidden_layers=4)


def test_the_limit_counts_an_address_space_cap():
    code = ("import resource; resource.setrlimit(resource.RLIMIT_AS, (3 << 30, resource.RLIM_INFINITY));"
            "from vins_lerobot.memory import available_bytes; print(available_bytes())")
    capped = int(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                                check=True).stdout)
    assert capped <= 3 << 30 < available_bytes() + (3 << 30) and resource.getrlimit(resource.RLIMIT_AS)[0] != 3 << 30


@pytest.mark.parametrize("field, value, words", [("n_candidates", 100_000_000, "a search of n_candidates=100000000"),
                                                 ("n_hidden_layers", 100_000, "n_hidden_layers=100000 needs about")])
def test_a_checkpoint_whose_config_is_too_large_is_refused_with_the_size(trained_checkpoints, tmp_path, field, value,
                                                                         words):
    import json
    import shutil

    from vins_lerobot.checkpoints import CheckpointError, check_checkpoint

    edited = tmp_path / "ckpt"
    shutil.copytree(trained_checkpoints["vins"], edited)
    config = json.loads((edited / "config.json").read_text())
    (edited / "config.json").write_text(json.dumps({**config, field: value}))
    with pytest.raises(CheckpointError, match=f"{words}.*GiB this machine has available"):
        check_checkpoint(edited)
