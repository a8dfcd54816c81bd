"""run_episodes: one loop for every actor (a policy, the scripted expert), in batches of the envs it is given."""

from vins_lerobot.envs.tasks import get_task, make_env
from vins_lerobot.eval.rollout import ExpertActor, PolicyActor, run_episodes
from vins_lerobot.experts import make_expert


def test_seeds_run_in_batches_of_the_envs_given_and_give_the_same_episodes_as_alone():
    task = get_task("push")
    seeds = [3, 4, 5, 6, 7]
    envs = [make_env(task) for _ in range(2)]
    try:
        batched = run_episodes(ExpertActor(make_expert(task)), task, seeds, envs=envs)
    finally:
        for env in envs:
            env.close()
    alone = [run_episodes(ExpertActor(make_expert(task)), task, [s])[0] for s in seeds]
    assert [r.seed for r in batched] == seeds and batched == alone
    assert sum(r.success for r in batched) >= 4  # the expert pushes the block to the goal


def test_a_policy_actor_shows_on_step_its_batch_and_action_before_the_postprocessor(trained_checkpoints):
    from vins_lerobot.checkpoints import load_policy

    policy, pre, post = load_policy(trained_checkpoints["bc"])
    seen = []

    def on_step(t, batch, action, steps):
        seen.append((t, tuple(batch["observation.state"].shape), tuple(action.shape), len(steps)))

    task = get_task("push")
    records = run_episodes(PolicyActor(policy, pre, post), task, [11, 12], on_step=on_step)
    assert len(records) == 2 and len(seen) == task.episode_steps
    assert seen[0] == (0, (2, 25), (2, 4), 2)
