"""The env registry: a task name on the command line -> its task record, env and scripted expert, per family.

Fetch tasks are named `reach`, `push`, `pick` (or their gymnasium ids); Meta-World tasks `metaworld/<task>-v3`.
"""

from __future__ import annotations

from vins_lerobot.envs import fetch, metaworld

FAMILIES = ("fetch", "metaworld")


def get_task(name_or_env_id: str):
    """The task record (`FetchTask` or `MetaWorldTask`) of a command-line name or a dataset's env id."""
    if name_or_env_id.startswith(f"{metaworld.FAMILY}/"):
        return metaworld.get_task(name_or_env_id)
    try:
        return fetch.get_task(name_or_env_id)
    except ValueError:
        raise ValueError(f"unknown task {name_or_env_id!r}; choose a Fetch task ({', '.join(fetch.TASKS)}) or a"
                         " Meta-World one (metaworld/<task>, e.g. metaworld/push-v3)") from None


def make_env(task, render_mode: str | None = None, **kwargs):
    task = get_task(task) if isinstance(task, str) else task
    module = metaworld if task.family == metaworld.FAMILY else fetch
    return module.make_env(task, render_mode=render_mode, **kwargs)


def make_expert(task):
    """The task's scripted expert: a function of one observation, with `name` and `version`."""
    task = get_task(task) if isinstance(task, str) else task
    if task.family == metaworld.FAMILY:
        return metaworld.MetaWorldExpert(task)
    from vins_lerobot.experts.scripted import make_expert as make_fetch_expert

    return make_fetch_expert(task.name)
