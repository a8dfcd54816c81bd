"""VINS: BC prior, dynamics model and negatively-sampled value function; acts by value-guided search."""

from __future__ import annotations

import copy
from typing import NamedTuple

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from vins_lerobot.policies.bc.modeling_bc import BCActor
from vins_lerobot.policies.common import (
    StatePolicy,
    dataset_transitions,
    mlp,
    one_torch_thread,
)
from vins_lerobot.policies.transitions import INDEX, DatasetTransitions
from vins_lerobot.policies.vins import losses
from vins_lerobot.policies.vins.configuration_vins import VinsConfig

CANDIDATE_SEED = 0  # seeds the candidates at every reset(), so rollouts are reproducible
HELDOUT_BLOCK = 25  # consecutive held-out frames per block of the search check's interval (frames correlate)


class DynamicsModel(nn.Module):
    """M(s, a) = s + f(s, a): predicts the next normalised state through its change, on the dims
    `predicted_indices` (default: all); the other dims are carried over unchanged."""

    def __init__(self, state_dim: int, action_dim: int, hidden_dim: int, n_hidden_layers: int,
                 predicted_indices: list[int] | None = None):
        super().__init__()
        predicted = list(range(state_dim)) if predicted_indices is None else predicted_indices
        self.register_buffer("predicted_indices", torch.tensor(predicted, dtype=torch.long), persistent=False)
        self.net = mlp(state_dim + action_dim, len(predicted), hidden_dim, n_hidden_layers)

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        delta = self.net(torch.cat([state, action], dim=-1))
        return state.index_add(-1, self.predicted_indices, delta)


class ValueFunction(nn.Module):
    """V(s, g) on a subset of the normalised state dims and the goal, LayerNorm in its hidden layers."""

    def __init__(self, state_indices: list[int], goal_dim: int, hidden_dim: int, n_hidden_layers: int):
        super().__init__()
        self.register_buffer("state_indices", torch.tensor(state_indices, dtype=torch.long), persistent=False)
        self.net = mlp(len(state_indices) + goal_dim, 1, hidden_dim, n_hidden_layers, layer_norm=True)

    def forward(self, state: Tensor, goal: Tensor) -> Tensor:
        x = torch.cat([state.index_select(-1, self.state_indices), goal], dim=-1)
        return self.net(x).squeeze(-1)


class Transitions(NamedTuple):
    """One minibatch's transitions, normalised: states (B, D), actions (B, m), the rest (B,)."""

    s: Tensor
    a_exec: Tensor  # the action the env executed (drives s')
    r: Tensor
    s_next: Tensor
    g: Tensor
    terminal: Tensor  # no bootstrap from s' (the episode ended, or s' is padding)
    real_next: Tensor  # s' is a real frame of the episode
    mc_return: Tensor | None  # G(s), where a loss needs it
    value_rows: Tensor  # the frames V and M train on (False: an episode held out to choose the search on)


def heldout_episodes(episode: Tensor, share: float) -> Tensor:
    """A mask of the frames of round(share x episodes) episodes spread evenly over the dataset (at least one where
    share > 0, never every episode): the ones V and M leave out."""
    episodes = torch.unique(episode)
    n_held = min(len(episodes) - 1, max(1, round(share * len(episodes)))) if share > 0 else 0
    if n_held <= 0:
        return torch.zeros_like(episode, dtype=torch.bool)
    picks = episodes[((torch.arange(n_held) + 0.5) * len(episodes) / n_held).long()]
    return torch.isin(episode, picks)


def _indices(names: list[str] | None, all_names: list[str], what: str) -> list[int]:
    """The dims `names` picks (None: all); names a state lacks are skipped (a preset serves tasks with and without an
    object), but some must be there."""
    if names is None:
        return list(range(len(all_names)))
    idx = [all_names.index(n) for n in names if n in all_names]
    if not idx:
        raise ValueError(f"none of the {what} {names} is a dim here ({all_names[:6]}...): name some of these")
    return idx


class VinsPolicy(StatePolicy):
    config_class = VinsConfig
    name = "vins"

    def __init__(self, config: VinsConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config, dataset_meta, dataset_stats)
        # Built for training (LeRobot passes the dataset's metadata): the dataset's transitions, by frame index.
        self.demos = None if dataset_meta is None else self.dataset_transitions(config, dataset_meta, dataset_stats)
        state_names = config.state_names
        c = config
        # pi_BC is built first, so a seed gives it bc's initial weights. With search=auto, M, V and the negative
        # samples draw from streams of their own: pi_BC then sees exactly bc's minibatches and learns bc's weights,
        # so a refused search acts as bc itself. search=on keeps the one stream its published runs used.
        self.bc = BCActor(c.state_dim, c.goal_dim, c.action_dim, c.hidden_dim, c.n_hidden_layers)
        own_streams = c.search == "auto"
        with torch.random.fork_rng(devices=[], enabled=own_streams):
            if own_streams:
                torch.manual_seed(torch.initial_seed() + 1)
            model_idx = None if c.model_state_names is None else _indices(c.model_state_names, state_names,
                                                                           "model_state_names")
            self.model = DynamicsModel(c.state_dim, c.action_dim, c.hidden_dim, c.n_hidden_layers, model_idx)
            value_idx = _indices(c.value_state_names, state_names, "value_state_names")
            c.check_search_action_names()
            self.value = ValueFunction(value_idx, c.goal_dim, c.hidden_dim, c.n_hidden_layers)
        self.value_target = copy.deepcopy(self.value).requires_grad_(False)
        self._noise = torch.Generator().manual_seed(torch.initial_seed() + 2) if own_streams else None
        perturb_idx = _indices(c.perturb_state_names, state_names, "perturb_state_names")
        self.register_buffer("perturb_indices", torch.tensor(perturb_idx, dtype=torch.long), persistent=False)
        share = c.search_holdout if c.search == "auto" and self.demos is not None else 0.0
        self.heldout = None if self.demos is None else heldout_episodes(self.demos.episode, share)
        self._search_validated = False  # True once validation episodes chose the search (the trainer's env)
        self._generator = torch.Generator()
        self.reset()

    @staticmethod
    def dataset_transitions(config: VinsConfig, dataset_meta, dataset_stats=None) -> DatasetTransitions:
        """The training dataset's transitions (policies/common.py)."""
        demos = dataset_transitions(config, dataset_meta, dataset_stats, config.gamma, config.reward)
        if max(demos.episode_lengths) < 2:
            raise ValueError("every episode of the dataset has one frame: VINS learns M and V from transitions s -> s',"
                             " which need episodes of 2 frames or more (bc trains on single frames)")
        return demos

    def get_optim_params(self):
        c = self.config
        return [
            {"params": list(self.bc.parameters()), "lr": c.lr},
            {"params": list(self.model.parameters()), "lr": c.model_lr},
            {"params": list(self.value.parameters()), "lr": c.value_lr},
        ]

    def reset(self, seed: int | None = None) -> None:
        """Reseed the candidates: with CANDIDATE_SEED, or `seed` (VINS+RL varies it per batch of episodes)."""
        self._generator.manual_seed(CANDIDATE_SEED if seed is None else seed)

    # Training: Algorithm 2, one minibatch.
    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        t = self.transitions(batch)
        l_bc = losses.bc_loss(self.bc(t.s, t.g), batch[ACTION])
        if not t.value_rows.all():  # V and M leave the held-out episodes out; BC learns from every frame
            if not t.value_rows.any():
                return l_bc, {"bc_loss": l_bc.item()}
            t = Transitions(*(x if x is None else x[t.value_rows] for x in t))
        l_model = self.model_loss(t.s, t.a_exec, t.s_next, mask=t.real_next)
        l_value, logs = self.value_losses(t)
        return l_bc + l_model + l_value, {"bc_loss": l_bc.item(), "model_loss": l_model.item(), **logs}

    def transitions(self, batch: dict[str, Tensor]) -> Transitions:
        """The minibatch's (s, a, r, s', g) with terminal flags and, where a loss needs it, G(s): the frame from the
        batch, the rest looked up by its index in the dataset's transitions."""
        c, demos = self.config, self.demos
        if demos is None:
            raise ValueError("the vins policy trains on its dataset's transitions and was built without them: build it"
                             " with the dataset's metadata (make_policy(cfg, ds_meta=dataset.meta)), as lerobot-train"
                             " and pipelines/train.py do")
        if INDEX not in batch:
            raise ValueError(f"a vins training batch needs each frame's '{INDEX}' (LeRobot's datasets give it)")
        rows = demos.rows(batch[INDEX])
        s, g = self.state(batch), self.goal(batch)
        demos.check_normalised(s, rows)
        s_next = demos.state[demos.next_row[rows]]
        real_next = demos.real_next[rows]
        terminal = demos.done[rows] | ~real_next
        # What the env executed drives s', where the dataset records it; otherwise the label.
        a_exec = demos.executed_action[rows] if demos.executed_action is not None else batch[ACTION]
        mc_return = demos.mc_return[rows] if c.needs_mc_return else None
        return Transitions(s, a_exec, demos.reward[rows], s_next, g, terminal, real_next, mc_return, ~self.heldout[rows])

    def value_losses(self, t: Transitions) -> tuple[Tensor, dict]:
        """V's whole loss on a minibatch's transitions: L_td (+ mu L_ns, + the weighted L_mc), and its logs."""
        c = self.config
        s, s_next, g, r, terminal, mc_return = t.s, t.s_next, t.g, t.r, t.terminal, t.mc_return
        if c.interpolate_states:
            s, s_next, g, r, terminal, mc_return = self.interpolate(s, s_next, g, r, terminal, t.real_next, mc_return)
        v_s, l_td = self.value_and_td_loss(s, g, r, s_next, terminal, c.value_clip)
        l_ns = None
        if c.negative_sampling:
            l_ns = self.ns_loss(s, g, anchor=mc_return if c.ns_anchor == "mc_return" else None,
                                v_min=c.value_clip)
        l_value = losses.value_loss(l_td, l_ns, c.ns_mu)
        logs = {"td_loss": l_td.item(), "value_mean": v_s.mean().item()}
        if l_ns is not None:
            logs["ns_loss"] = l_ns.item()
        if c.mc_value_weight > 0:
            l_mc = losses.monte_carlo_value_loss(v_s, mc_return)
            l_value = l_value + c.mc_value_weight * l_mc
            logs["mc_loss"] = l_mc.item()
        if c.action_ns_margin > 0:
            l_ans = self.action_ns_loss(t.s, t.a_exec, t.g)
            l_value = l_value + c.ns_mu * l_ans
            logs["action_ns_loss"] = l_ans.item()
        return l_value, logs

    def action_ns_loss(self, s: Tensor, a: Tensor, g: Tensor) -> Tensor:
        """L_ans on the demonstration actions a, each moved as the search moves its candidates (radius alpha)."""
        c = self.config
        xi = (torch.rand(a.shape, generator=self._noise, dtype=a.dtype) * 2 - 1) * self.searched_dims()
        a_neg = (a + c.alpha * xi.to(a.device)).clamp(-1.0, 1.0)
        with torch.no_grad():  # V learns the ranking; M is trained on the real transitions only
            m_pos, m_neg = self.model(s, a), self.model(s, a_neg)
            v_target_m = self.value_target(m_pos, g)
        margin = c.action_ns_margin * torch.linalg.vector_norm(a_neg - a, dim=-1) / c.alpha
        return losses.action_negative_sampling_loss(self.value(m_neg, g), v_target_m, margin)

    def model_loss(self, s: Tensor, a: Tensor, s_next: Tensor, mask: Tensor | None = None) -> Tensor:
        """L_model on the dims M predicts (all by default)."""
        predicted = self.model.predicted_indices
        return losses.model_loss(self.model(s, a)[:, predicted], s_next[:, predicted], mask=mask)

    def value_and_td_loss(self, s: Tensor, g: Tensor, r: Tensor, s_next: Tensor, terminal: Tensor,
                          v_min: float | None = None) -> tuple[Tensor, Tensor]:
        """V(s) and L_td, bootstrapped from the target network (target clipped to [v_min, 0] if given)."""
        v_s = self.value(s, g)
        with torch.no_grad():
            v_target_next = self.value_target(s_next, g)
        return v_s, losses.td_loss(v_s, r, v_target_next, terminal, self.config.gamma, v_min, self._v_max(v_min))

    def ns_loss(self, s: Tensor, g: Tensor, anchor: Tensor | None = None, v_min: float | None = None) -> Tensor:
        """L_ns on perturbed copies of the (demonstration) states s; the anchor defaults to V_target(s)."""
        s_tilde, dist = self.perturb(s)
        if anchor is None:
            with torch.no_grad():
                anchor = self.value_target(s, g)
        return losses.negative_sampling_loss(self.value(s_tilde, g), anchor, dist, self.config.ns_lambda, v_min,
                                             self._v_max(v_min))

    def _v_max(self, v_min: float | None) -> float:
        """The roof of the clipped targets: v_max once the reward range is known (0 for the success reward)."""
        c = self.config
        return c.v_max if v_min is not None and c.horizon is not None else 0.0

    def interpolate(self, s, s_next, g, r, terminal, real_next, mc_return):
        """Append s_b = s + b (s' - s), b ~ U[0, 1], to the value batch: s_b is worth (1 - b) r + V(s')."""
        b = torch.rand(s.shape[0], 1, generator=self._noise, dtype=s.dtype).to(s.device) * real_next[:, None]  # 0 past the end
        s_b = s + b * (s_next - s)
        cat = torch.cat
        mc_return_b = None if mc_return is None else cat([mc_return.reshape(-1), mc_return.reshape(-1) - b[:, 0] * r])  # G_t - b r_t
        return (cat([s, s_b]), cat([s_next, s_next]), cat([g, g]), cat([r, (1 - b[:, 0]) * r]),
                cat([terminal, terminal]), mc_return_b)

    def perturb(self, s: Tensor) -> tuple[Tensor, Tensor]:
        """s~ = s + sigma * N(0, I) on the perturbed dims; returns s~ and ||s - s~||."""
        idx = self.perturb_indices
        noise = self.config.perturb_sigma * torch.randn(s.shape[0], len(idx), generator=self._noise,
                                                        dtype=s.dtype).to(s.device)
        s_tilde = s.clone()
        s_tilde[:, idx] += noise
        return s_tilde, torch.linalg.vector_norm(noise, dim=-1)

    @torch.no_grad()
    def update(self) -> None:
        """V_target <- V_target + tau (V - V_target); LeRobot calls this after every optimizer step."""
        torch._foreach_lerp_(list(self.value_target.parameters()), list(self.value.parameters()), self.config.tau)

    # Acting: the induced policy.
    @one_torch_thread
    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        c = self.config
        s, g = self.state(batch), self.goal(batch)
        if not c.searches:
            return self.bc(s, g) if c.use_bc_prior else torch.zeros(s.shape[0], c.action_dim, device=s.device)
        return self.search_actions(s, g)

    @torch.no_grad()
    def search_actions(self, s: Tensor, g: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """The search's action for each state, (B, m): the chosen candidate around a0."""
        candidates = self.candidates(s, g, generator)  # (B, k, m)
        scores = self.score_candidates(s, g, candidates)  # (B, k)
        best = self.choose(scores)
        return candidates[torch.arange(len(best), device=best.device), best]

    # Choosing the search (search=auto).
    def set_search_choice(self, chosen: bool, reason: str, validated: bool = True) -> None:
        """Record what search=auto chose and why; validation episodes' choice stands over the held-out check's."""
        self.config.search_chosen, self.config.search_reason = chosen, reason
        self._search_validated = self._search_validated or validated

    @torch.no_grad()
    def heldout_search_check(self) -> tuple[bool, str]:
        """Whether the search moves BC's action closer to the expert's on the demonstration episodes V and M left
        out: the mean change of ||a - a_expert|| (normalised action units) must be below 0 with a 95% bound, its
        interval over blocks of consecutive frames. Otherwise BC's action is kept."""
        c, demos = self.config, self.demos
        rows = torch.nonzero(self.heldout).flatten()
        if len(rows) < 2 * HELDOUT_BLOCK:
            return False, (f"too few held-out demonstration frames to check the search on ({len(rows)}; search_holdout"
                           f"={c.search_holdout:g} of {len(demos.episode_lengths)} episodes): BC's action")
        s, g, a_expert = demos.state[rows], demos.goal[rows], demos.action[rows]
        generator = torch.Generator().manual_seed(CANDIDATE_SEED)
        a0 = self.bc(s, g)
        searched = torch.cat([self.search_actions(s[i:i + 512], g[i:i + 512], generator)
                              for i in range(0, len(rows), 512)])
        change = (searched - a_expert).norm(dim=-1) - (a0 - a_expert).norm(dim=-1)
        n_blocks = len(change) // HELDOUT_BLOCK
        blocks = change[:n_blocks * HELDOUT_BLOCK].reshape(n_blocks, HELDOUT_BLOCK).mean(dim=1)
        mean, half = float(change.mean()), 1.96 * float(blocks.std()) / n_blocks ** 0.5
        ranking = self.expert_ranking(s, g, a_expert, a0)
        chosen = mean + half < 0
        n_episodes = len(torch.unique(demos.episode[rows]))
        verdict = "the search" if chosen else "BC's action"
        return chosen, (f"held-out demonstrations ({n_episodes} episodes, {len(rows)} frames V and M did not train on):"
                        f" the search changes the distance to the expert's action by {mean:+.4f} [{mean - half:+.4f},"
                        f" {mean + half:+.4f}]; V(M) ranks the expert's action above BC's in {100 * ranking:.0f}%:"
                        f" {verdict}")

    @torch.no_grad()
    def expert_ranking(self, s: Tensor, g: Tensor, a_expert: Tensor, a0: Tensor | None = None) -> float:
        """P[V(M(s, a_expert)) > V(M(s, a0))], a0 = pi_BC(s): how often V through M ranks the expert's action above
        BC's, the comparison the search makes."""
        a0 = self.bc(s, g) if a0 is None else a0
        return float((self.value(self.model(s, a_expert), g) > self.value(self.model(s, a0), g)).float().mean())

    def _save_pretrained(self, save_directory) -> None:
        """Choose the search (search=auto) on the held-out episodes unless validation episodes chose it."""
        if self.config.search == "auto" and self.demos is not None and not self._search_validated:
            self.set_search_choice(*self.heldout_search_check(), validated=False)
        super()._save_pretrained(save_directory)

    def choose(self, scores: Tensor) -> Tensor:
        """The index of the candidate the induced policy takes, (B,): the highest V, unless it beats a0's
        (candidate 0) by no more than `search_margin`, when a0 is kept. Every caller of the search chooses here."""
        best = scores.argmax(dim=1)
        if self.config.search_margin > 0:
            rows = torch.arange(len(best), device=best.device)
            gain = scores[rows, best] - scores[:, 0]
            best = torch.where(gain > self.config.search_margin, best, torch.zeros_like(best))
        return best

    @torch.no_grad()
    def candidates(self, s: Tensor, g: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """a0 + alpha * xi_i, xi_i ~ U[-1, 1]^m (zero on dims outside search_action_names), clipped to the action
        box; candidate 0 is a0 itself."""
        c = self.config
        a0 = self.bc(s, g) if c.use_bc_prior else torch.zeros(s.shape[0], c.action_dim, device=s.device)
        xi = torch.rand(s.shape[0], c.n_candidates, c.action_dim, generator=generator or self._generator) * 2 - 1
        cands = (a0[:, None] + c.alpha * (xi * self.searched_dims()).to(s.device)).clamp(-1.0, 1.0)
        cands[:, 0] = a0
        return cands

    def searched_dims(self) -> Tensor:
        """1 on the action dims the search moves (search_action_names; all by default), 0 where a0's value is kept."""
        c = self.config
        if c.search_action_names is None:
            return torch.ones(c.action_dim)
        return torch.tensor([float(n in c.search_action_names) for n in c.action_names])

    @torch.no_grad()
    def score_candidates(self, s: Tensor, g: Tensor, candidates: Tensor) -> Tensor:
        """V(M(s, a)) for every candidate, in one batched pass: (B, k); with search_horizon H > 1, V of the state
        M reaches after the candidate and H - 1 steps of pi_BC."""
        if self.config.search_horizon == 1:
            return self.predict_and_score(s, g, candidates)[1]
        b, k, _ = candidates.shape
        predicted = self.model(s[:, None].expand(b, k, s.shape[-1]), candidates)  # V only of the last state
        g = g[:, None].expand(b, k, g.shape[-1])
        for _ in range(self.config.search_horizon - 1):
            predicted = self.model(predicted, self.bc(predicted, g))
        return self.value(predicted, g)

    @torch.no_grad()
    def predict_and_score(self, s: Tensor, g: Tensor, candidates: Tensor) -> tuple[Tensor, Tensor]:
        """M(s, a) for every candidate, (B, k, D), and its V, (B, k)."""
        b, k, _ = candidates.shape
        predicted = self.model(s[:, None].expand(b, k, s.shape[-1]), candidates)
        return predicted, self.value(predicted, g[:, None].expand(b, k, g.shape[-1]))

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch)[:, None]
