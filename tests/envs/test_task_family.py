"""A task family is one module and a registry line: the example in docs/data.md makes demonstrations and trains."""

import re
import types
from pathlib import Path

import numpy as np

from vins_lerobot.envs import tasks
from vins_lerobot.envs.tasks import SceneTask, Task

DOC = Path(__file__).resolve().parents[2] / "docs" / "data.md"


def members(protocol) -> set[str]:
    """A Protocol's own attributes and methods (its annotations and defined names)."""
    own = set(getattr(protocol, "__annotations__", {})) | {n for n in vars(protocol) if not n.startswith("_")}
    return own


def documented_family() -> types.ModuleType:
    text = DOC.read_text()
    block = re.search(r"### A new task family.*?```python\n(.*?)```", text, re.S).group(1)
    module = types.ModuleType("point")
    exec(compile(block, str(DOC), "exec"), module.__dict__)  # the docs' own code, as a module
    return module


def test_both_families_implement_the_whole_task_protocol():
    for task in (tasks.get_task("push"), tasks.get_task("metaworld/push-v3")):
        missing = sorted(m for m in members(Task) | members(SceneTask) if not hasattr(task, m))
        assert not missing, f"{type(task).__name__} lacks {missing}"
        assert tasks.get_task(task.env_id) == task and set(task.observation_features()) == set(
            task.observation_frames(tasks.make_env(task).reset(seed=0)[0]))


def test_the_documented_family_makes_a_dataset_and_trains(monkeypatch, tmp_path, train_config):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vins_lerobot import experts
    from vins_lerobot.data.demos import DemoConfig, make_demos
    from vins_lerobot.training.in_memory import train

    point = documented_family()
    monkeypatch.setitem(tasks.FAMILIES, "point", point)
    monkeypatch.setitem(experts.EXPERT_FACTORIES, "point", lambda task: point.PointExpert())
    task = tasks.get_task("point/reach")
    assert not sorted(m for m in members(Task) if not hasattr(task, m))  # the core protocol, nothing more
    make_demos(DemoConfig(task="point/reach", n=4, out=tmp_path / "point"), progress=False)
    ds = LeRobotDataset("local/point", root=tmp_path / "point")
    assert ds.meta.total_episodes == 4 and ds.meta.features["observation.state"]["names"] == ["x", "y"]
    last = ds.hf_dataset.with_format("numpy")[:]
    assert last["next.success"][-1] and np.all(np.abs(last["observation.state"]) <= 1)
    result = train(train_config("bc", tmp_path / "point", tmp_path / "run", steps=10), progress=False)
    assert result.steps == 10 and (result.output_dir / "checkpoints" / "last").exists()
    from vins_lerobot.eval.rollout import PolicyActor, run_episodes

    records = run_episodes(PolicyActor(result.policy, result.preprocessor, result.postprocessor), task, [100, 101, 102])
    assert [r.seed for r in records] == [100, 101, 102] and {r.outcome for r in records} <= {
        "success", "reached_goal_then_left", "moved_not_to_goal"}
