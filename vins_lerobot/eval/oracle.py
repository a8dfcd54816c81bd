"""The "oracle model" ablation: the true simulator in place of M to score VINS's candidate actions.

For each env and candidate, the task's `simulate` restores the env's state and applies the action with the env's
own `step`, exactly as a rollout does; the resulting observation is the candidate's next state, scored by V
through the policy's own preprocessor. About 1-2 ms per candidate here, so oracle evaluation uses fewer
candidates (`n_candidates`) than the learned model.
"""

from __future__ import annotations

import torch

from vins_lerobot.data.features import observation_batch


@torch.no_grad()
def oracle_induced_action(policy, preprocessor, task, envs: list, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """VINS's induced action with V scoring simulated next states instead of M's predictions."""
    s, g = policy.state(batch), policy.goal(batch)  # normalised
    candidates = policy.candidates(s, g)  # (B, k, m)
    b, k, _ = candidates.shape
    nexts = [o for i, env in enumerate(envs) for o in task.simulate(env, candidates[i].cpu().numpy())]
    normalised = policy.state(preprocessor(observation_batch(task, nexts))).reshape(b, k, -1)
    scores = policy.value(normalised, g[:, None].expand(b, k, g.shape[-1]))
    best = policy.choose(scores)
    return candidates[torch.arange(b), best]
