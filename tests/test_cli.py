"""The command-line conventions every stage shares: LeRobot's flag spelling, dashed spellings read the same."""

import pytest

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
