"""The scripted experts, one family at a time, above the envs they act in."""

from vins_lerobot.envs.fetch import FAMILY as FETCH
from vins_lerobot.envs.metaworld import FAMILY as METAWORLD
from vins_lerobot.envs.tasks import get_task
from vins_lerobot.experts.metaworld import MetaWorldExpert
from vins_lerobot.experts.scripted import (
    EXPERTS,
    PickAndPlaceExpert,
    PushExpert,
    ReachExpert,
)
from vins_lerobot.experts.scripted import make_expert as make_fetch_expert

# A task family -> its expert of a task record; a new family adds its line here.
EXPERT_FACTORIES = {FETCH: lambda task: make_fetch_expert(task.name), METAWORLD: MetaWorldExpert}


def make_expert(task):
    """The task's scripted expert (a task record or its name): a function of one observation, with `name` and
    `version`."""
    task = get_task(task) if isinstance(task, str) else task
    return EXPERT_FACTORIES[task.family](task)


__all__ = ["EXPERTS", "EXPERT_FACTORIES", "MetaWorldExpert", "PickAndPlaceExpert", "PushExpert", "ReachExpert",
           "make_expert"]
