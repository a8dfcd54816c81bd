from vins_lerobot.experts.scripted import (
    EXPERTS,
    PickAndPlaceExpert,
    PushExpert,
    ReachExpert,
    make_expert,
)

__all__ = ["EXPERTS", "PickAndPlaceExpert", "PushExpert", "ReachExpert", "make_expert"]
