"""The command-line conventions every stage shares: LeRobot's flag spelling, dashed spellings read the same."""

import subprocess
import sys

import pytest

from vins_lerobot import cli
from vins_lerobot.cli import ArgumentParser


def parser():
    p = ArgumentParser()
    p.add_argument("--perturb_step", type=int, default=10)
    p.add_argument("--eval.n_episodes", dest="n_episodes", type=int, default=500)
    p.add_argument("--no_progress", action="store_true")
    return p


def test_options_are_spelled_like_lerobot_s_and_a_dashed_spelling_is_the_same_option():
    a = parser().parse_args(["--perturb-step", "3", "--eval.n-episodes=7", "--no-progress"])
    assert (a.perturb_step, a.n_episodes, a.no_progress) == (3, 7, True)
    assert parser().parse_args(["--perturb_step=4"]).perturb_step == 4
    with pytest.raises(SystemExit):  # a flag that exists in neither spelling is still an error
        parser().parse_args(["--perturb-steps", "3"])


def test_a_dashed_option_name_cannot_be_declared():
    with pytest.raises(ValueError, match="spell options with underscores"):
        ArgumentParser().add_argument("--keep-failures", action="store_true")


def test_the_parser_reads_field_help_only_for_help_and_restores_it():
    from draccus.wrappers import docstring

    from vins_lerobot.policies.vins.configuration_vins import VinsConfig

    original = docstring.get_attribute_docstring
    assert "target update" in original(VinsConfig, "tau").comment_inline  # what --help shows for --policy.tau
    with cli.help_text_only_for_help(["--steps=5"]):
        assert docstring.get_attribute_docstring(VinsConfig, "tau") == docstring.AttributeDocString()
    with cli.help_text_only_for_help(["--help"]):
        assert docstring.get_attribute_docstring is original
    assert docstring.get_attribute_docstring is original


def assert_ends_interrupted(script: str, code: int) -> None:
    """`script`, a stage run by run_cli, ends with exit `code` and the one interrupted line."""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == code, done.stderr
    assert done.stderr.strip().splitlines() == ["interrupted: nothing was written"], done.stderr


def test_a_signal_inside_an_import_under_redirect_stderr_that_runs_a_helper_ends_in_one_line(tmp_path):
    # What `import gymnasium_robotics` does at start-up: stderr redirected, and pyGLFW's probe waiting on its pipes.
    (tmp_path / "slow_import.py").write_text(
        "import os, signal, subprocess, sys\n"
        "helper = subprocess.Popen([sys.executable, '-c', 'print(input())'], stdin=subprocess.PIPE,"
        " stdout=subprocess.PIPE, text=True)\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "helper.communicate('x')\n")
    script = ("import contextlib, io, sys\n"
              f"sys.path.insert(0, {str(tmp_path)!r})\n"
              "from vins_lerobot.cli import run_cli\n"
              "def main():\n"
              "    with contextlib.redirect_stderr(io.StringIO()):\n"
              "        import slow_import\n"
              "    return 0\n"
              "sys.exit(run_cli(main, 'nothing was written'))\n")
    assert_ends_interrupted(script, 143)


@pytest.mark.parametrize("ends", ["refused", "returns 1"])
def test_an_error_a_library_makes_of_a_signal_ends_as_interrupted_not_as_bad_input(ends):
    # What torch does with a Ctrl-C inside a tensor's construction: a bare except, then an error of its own.
    script = ("import os, signal, sys\n"
              "from vins_lerobot.cli import refused, run_cli\n"
              "def load():\n"
              "    try:\n"
              "        os.kill(os.getpid(), signal.SIGINT)\n"
              "    except BaseException:\n"
              "        raise ValueError('could not determine the shape of object type') from None\n"
              "def main():\n"
              "    try:\n"
              "        load()\n"
              "    except ValueError as e:\n"
              f"        return {'refused(str(e))' if ends == 'refused' else '1'}\n"
              "    return 0\n"
              "sys.exit(run_cli(main, 'nothing was written'))\n")
    assert_ends_interrupted(script, 130)


@pytest.mark.parametrize("how", ["kernel", "safetensors"])
def test_a_disk_that_fills_up_while_a_stage_writes_ends_in_one_line_naming_the_path(tmp_path, monkeypatch, capsys, how):
    # the kernel's ENOSPC and safetensors' wording of it are both a full disk
    import signal

    from vins_lerobot import cli

    def main():
        cli.writes_to(tmp_path / "out")
        if how == "kernel":  # /dev/full: every write fails as on a full disk
            with open("/dev/full", "w") as f:
                f.write("x")
            raise AssertionError("/dev/full took the write")
        raise RuntimeError("Error while serializing: I/O error: No space left on device (os error 28)")

    monkeypatch.setattr(sys, "argv", ["stage.py"])
    monkeypatch.setattr(cli, "_output", [])
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = cli.run_cli(main, "nothing was written")
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith(f"stage.py: error: the disk filled up while writing {tmp_path / 'out'} (")
    assert "free there now" in err[0] and err[0].endswith("(nothing was written)")


def test_a_full_disk_is_read_from_the_exception_or_its_cause():
    import errno

    from vins_lerobot.disk import is_disk_full

    inner = OSError(errno.ENOSPC, "No space left on device")
    try:
        try:
            raise inner
        except OSError as e:
            raise ValueError("could not save") from e
    except ValueError as outer:
        assert is_disk_full(outer)
    assert not is_disk_full(OSError(errno.EACCES, "Permission denied")) and not is_disk_full(ValueError("bad"))


def _stage_config():
    from dataclasses import dataclass, field
    from pathlib import Path

    @dataclass
    class Stage:
        policy_path: Path | None = None  # a pretrained_model folder
        n_episodes: int = 500
        overwrite: bool = False
        progress: bool = True
        seed: list[int] = field(default_factory=lambda: [0])
        task: str | None = None

    return Stage


FLAGS = {"policy.path": "policy_path", "eval.n_episodes": "n_episodes", "env": "task"}


def test_a_stage_s_config_parses_in_lerobot_s_spelling_with_argparse_s_shorthands():
    from pathlib import Path

    Stage = _stage_config()
    cfg = cli.parse_config(Stage, ["--policy.path=ckpt", "--eval.n_episodes", "7", "--overwrite", "--no_progress",
                                   "--seed", "1", "2", "-3", "--env=push"], "", FLAGS)
    assert cfg == Stage(policy_path=Path("ckpt"), n_episodes=7, overwrite=True, progress=False, seed=[1, 2, -3], task="push")
    assert cli.parse_config(Stage, ["--no-progress"], "", FLAGS) == Stage(progress=False)  # a dashed spelling, the same
    assert cli.parse_config(Stage, ["--overwrite=false", "--progress", "true"], "", FLAGS) == Stage()
    assert cli.parse_config(Stage, [], "", FLAGS) == Stage()


@pytest.mark.parametrize("argv, words", [
    (["--eval.n_episodes", "x"], "--eval.n_episodes"),  # the flag, not the field it sets
    (["--n_episodes=3"], "unrecognized flag --n_episodes"),  # one spelling a field
    (["--nope", "1"], "unrecognized flag --nope"),
    (["--env"], "--env expects a value"),
])
def test_a_bad_flag_ends_in_one_line_naming_it_with_exit_2(argv, words, capsys):
    with pytest.raises(SystemExit) as e:
        cli.parse_config(_stage_config(), argv, "", FLAGS)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and "error:" in err[0], err


def test_help_names_the_flags_not_the_fields(capsys):
    with pytest.raises(SystemExit) as e:
        cli.parse_config(_stage_config(), ["--help"], "what the stage does", FLAGS)
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--policy.path" in out and "--eval.n_episodes" in out and "a pretrained_model folder" in out
    assert "--policy_path" not in out and "--n_episodes" not in out
