"""VINS (Luo, Xu, Ma, ICLR 2020): `--policy.type=vins`. Every knob the paper names is a field here."""

from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from vins_lerobot.policies.common import StatePolicyConfig
from vins_lerobot.policies.presets import DEFAULT_N_CANDIDATES
from vins_lerobot.policies.transitions import REWARD, REWARD_SOURCES

NS_ANCHORS = ("target", "mc_return")
# "auto": the search or BC's own action, whichever the data shows better (below); "on": always the search (the
# paper); "off": always BC's action, a0 = pi_BC(s).
SEARCH_MODES = ("auto", "on", "off")
SEARCH_BATCH = 10  # states searched at once (the evaluator steps 10 envs together), for the memory check
DEFAULT_SEARCH_HOLDOUT = 0.2  # the share of episodes V and M leave out, to choose the search on, without an env


@PreTrainedConfig.register_subclass("vins")
@dataclass
class VinsConfig(StatePolicyConfig):
    """One policy holding VINS's three learned parts, trained together (Algorithm 2):

    - the BC prior pi_BC(s, g) (MSE on actions);
    - the dynamics model M(s, a), predicting the normalised state change (l2-norm loss);
    - the value V(s, g) and its target network, trained with TD (gamma, the reward `reward`: by default -1 per
      step until success, from next.success; no bootstrap past the episode's end) plus mu x negative sampling: a perturbed state
      s~ = s + sigma * N(0, I) on `perturb_state_names` is worth V_target(s) - lambda ||s - s~||
      (or G(s) - lambda ||s - s~|| with `ns_anchor=mc_return`, G the demonstration's Monte-Carlo return).
      Two departures from the paper bound V by design (both on by default): TD targets and anchors are
      clipped to [v_min, v_max], the range of every return (`clip_targets`), and V(s) is also regressed on G(s)
      on demonstration states (`mc_value_weight`). The paper-literal value function is
      `clip_targets=false mc_value_weight=0`.

    All distances and perturbations are in normalised units (the dataset's std). The goal is kept fixed
    under perturbation and carried unchanged through M. `select_action` is the induced policy: k
    candidates a0 + alpha * xi, xi ~ U[-1, 1]^m (a0 itself among them), the one whose predicted next
    state has the highest V wins; a0 is pi_BC(s) or, with `use_bc_prior=false`, 0 (then use alpha ~1).
    """

    # Value function V and its target network.
    # V's inputs (+ the goal) and the dims a negative sample moves: None is every state dim, unless the task preset
    # names a subset (Fetch's: positions for V, the gripper's for the perturbation; policies/presets.py).
    value_state_names: list[str] | None = None
    value_lr: float = 1e-3  # Adam learning rate of V
    gamma: float = 1.0  # discount; the paper uses none
    tau: float = 0.01  # target update V_target <- V_target + tau (V - V_target), after every step
    # Every return of r in reward_range over at most `horizon` steps lies in [v_min, v_max] ([-horizon, 0] for the
    # success reward with gamma = 1). The paper's losses leave V unbounded: L_ns's target V_target(s) - lambda d
    # feeds back into V_target, and on noisy Push 100 V sank 86 steps below the return by 30,000 steps. Clipping the
    # TD target and the L_ns anchor to [v_min, v_max] bounds V by design; `clip_targets=false` is the paper-literal
    # behaviour.
    clip_targets: bool = True
    # r_t: "success" = the paper's -1 per step until success, from next.success (a dataset without it counts each
    # demonstration's last frame as its success); "dataset" = the dataset's own next.reward.
    reward: str = "success"
    # The most steps an episode lasts, and [r_min, r_max] of every reward; None: read from the training dataset when
    # the policy is built (its longest episode; [-1, 0] for the success reward, next.reward's range otherwise).
    horizon: int | None = None
    reward_range: list[float] | None = None
    # Negative sampling.
    perturb_state_names: list[str] | None = None  # dims of s~ != s (None: every state dim, or the preset's)
    perturb_sigma: float = 0.5  # std of the gaussian perturbation, normalised units
    ns_lambda: float = 5.0  # lambda: value lost per normalised unit of distance (value in steps)
    ns_mu: float = 1.0  # mu: weight of L_ns in the value loss
    # V's level. The paper's losses give V none of its own: L_ns's spillover lowers V(s), V_target (its anchor)
    # follows, and with gamma = 1 only the episodes' last frames pull back; on noisy Push 100 V sank below every
    # return. Regressing V(s) on the demonstration's return G(s) (known exactly on demonstration states),
    # L_mc = (G(s) - V(s))^2 with this weight, holds the level while L_ns keeps its drop relative to V_target.
    # Not in the paper: 0 and clip_targets=false are the paper-literal value function.
    mc_value_weight: float = 1.0
    # Dynamics model M.
    model_lr: float = 1e-3  # Adam learning rate of M
    # The dims M predicts and is trained on (None: the whole state); the others it carries over unchanged,
    # so V should read only predicted dims. E.g. V's own dims, sparing M the velocities it need not learn.
    model_state_names: list[str] | None = None
    # Induced policy (random shooting around a0).
    n_candidates: int | None = None  # k (None: the task preset's, or the paper's DEFAULT_N_CANDIDATES)
    alpha: float = 0.1  # search radius around a0, in action units
    # Open choices of the search (eval-time; the defaults are the paper's): the action dims it perturbs
    # (None: all; the others keep a0's value, e.g. ["dx", "dy", "dz"] keeps BC's gripper command), and the
    # margin by which a candidate's V must beat V(M(s, a0)) to replace a0 (0: the plain argmax).
    search_action_names: list[str] | None = None
    search_margin: float = 0.0
    # Whether to search at all (SEARCH_MODES). The paper's one-step search undid a good BC wherever V through M could
    # not rank next states (Meta-World, clean Pick): "auto" keeps BC's action there.
    search: str = "auto"
    # The share of demonstration episodes V and M leave out, on which `search=auto` is chosen when no validation env
    # is known (BC trains on every episode). None: DEFAULT_SEARCH_HOLDOUT, or 0 where the trainer validates on an env.
    search_holdout: float | None = None
    # What `search=auto` chose (True: the search, False: BC's action; None: not chosen yet, which searches, as
    # checkpoints from before the choice existed did) and the one line saying why; written when a checkpoint is.
    search_chosen: bool | None = None
    search_reason: str | None = None
    # Ablations and alternatives the study measures (results/table2.md, docs/evaluation-and-study.md); each default
    # is the method's.
    negative_sampling: bool = True  # false: the "w/o NS" ablation (TD only)
    # The value s~ is pulled towards: "target" = V_target(s) (the paper), "mc_return" = the demonstration's
    # Monte-Carlo return G(s) (an absolute anchor; V's drop off the data then shrinks as V(s) sinks below G).
    ns_anchor: str = "target"
    # Negatives at the search's scale (not in the paper): V is also trained on the next states the search compares,
    # V(M(s, a + delta)) -> V_target(M(s, a)) - action_ns_margin ||delta|| / alpha, delta drawn as the search draws its
    # candidates (radius alpha, the searched dims), a the executed demonstration action, M not trained by it: an
    # action off the demonstration by the search radius is worth action_ns_margin steps less. 0: off.
    action_ns_margin: float = 0.0
    # Augmentation the paper mentions: also train V on s_b = s + b (s' - s), b ~ U[0, 1], between consecutive
    # demonstration states, with the interpolated TD target (1 - b) r + gamma V_target(s').
    interpolate_states: bool = False
    use_bc_prior: bool = True  # a0 = pi_BC(s) ("option 1"); false: a0 = 0 (the "w/o BC" ablation)
    # Steps the search looks ahead (not in the paper, which scores V(M(s, a))): each candidate is taken for the first
    # step, then pi_BC acts in M for the remaining search_horizon - 1, and the candidate is scored by V of the last
    # predicted state (the constant -1 a step is the same for every candidate).
    search_horizon: int = 1

    n_networks = 4  # pi_BC, M, V and V's target

    @property
    def searches(self) -> bool:
        """Whether select_action searches (True) or takes a0 = pi_BC(s) (False)."""
        if self.search == "auto":
            return self.search_chosen is not False
        return self.search == "on"

    def check_search_action_names(self) -> None:
        """search_action_names must be action dims, once the action's names are known (read from the dataset)."""
        if self.search_action_names is None or self.action_names is None:
            return
        unknown = sorted(set(self.search_action_names) - set(self.action_names))
        if unknown:
            raise ValueError(f"search_action_names must be a non-empty subset of {self.action_names}, got"
                             f" {self.search_action_names}")

    def resolve_inputs(self, dataset_meta=None) -> None:
        """The inputs (StatePolicyConfig's), then, from the training dataset's metadata, what is left unset of the
        returns' range (the longest episode; the reward's range, [-1, 0] for the success reward) and of the search
        choice's held-out share: everything read from the dataset is resolved here, before any network is built."""
        super().resolve_inputs(dataset_meta)
        if self.n_candidates is None:  # neither given nor set by the task preset
            self.n_candidates = DEFAULT_N_CANDIDATES
        if dataset_meta is None:  # a checkpoint: resolved when it was trained
            return
        root = getattr(dataset_meta, "root", "the dataset")
        if self.reward == "dataset" and REWARD not in dataset_meta.features:
            raise ValueError(f"--policy.reward=dataset reads {REWARD}, which the dataset lacks (it has"
                             f" {sorted(dataset_meta.features)}): use --policy.reward=success or add the column")
        if self.horizon is None:
            self.horizon = int(max(dataset_meta.episodes["length"]))
        if self.reward_range is None and self.reward == "success":
            self.reward_range = [-1.0, 0.0]
        elif self.reward_range is None:
            stats = (dataset_meta.stats or {}).get(REWARD) or {}
            if "min" not in stats or "max" not in stats:
                raise ValueError(f"{root}/meta/stats.json has no range of {REWARD}, which --policy.reward=dataset"
                                 " bounds V by: recompute the dataset's stats, or pass --policy.reward_range")
            self.reward_range = [float(min(stats["min"])), float(max(stats["max"]))]
        if self.search_holdout is None:
            self.search_holdout = DEFAULT_SEARCH_HOLDOUT

    def _discounted_steps(self) -> float:
        """sum_{t < horizon} gamma^t: what a reward of 1 every step sums to."""
        if self.horizon is None:
            raise ValueError("the vins policy's horizon is not known yet: build it with the training dataset's metadata"
                             " (make_policy(cfg, ds_meta=...)) or pass --policy.horizon")
        g = self.gamma
        return float(self.horizon) if g == 1 else (1 - g ** self.horizon) / (1 - g)

    @property
    def v_min(self) -> float:
        """The lowest return possible: min(r_min, 0) x sum_{t < horizon} gamma^t (episodes may end early)."""
        return min(self.reward_bounds[0], 0.0) * self._discounted_steps()

    @property
    def v_max(self) -> float:
        """The highest return possible: max(r_max, 0) x sum_{t < horizon} gamma^t."""
        return max(self.reward_bounds[1], 0.0) * self._discounted_steps()

    @property
    def reward_bounds(self) -> tuple[float, float]:
        return tuple(self.reward_range) if self.reward_range is not None else (-1.0, 0.0)

    @property
    def value_clip(self) -> float | None:
        """The floor TD targets and L_ns anchors are clipped to, or None (`clip_targets=false`); v_max is the roof."""
        return self.v_min if self.clip_targets else None

    @property
    def needs_mc_return(self) -> bool:
        return (self.negative_sampling and self.ns_anchor == "mc_return") or self.mc_value_weight > 0

    # observation_delta_indices and reward_delta_indices stay None: s', r_t and G(s) are looked up by the frame's
    # index in the dataset's own columns (policies/transitions.py), which costs no more to load than a BC frame.

    def __post_init__(self):
        super().__post_init__()
        if self.n_candidates is not None and self.n_candidates < 1:
            raise ValueError(f"n_candidates must be >= 1, got {self.n_candidates}")
        if self.n_candidates is not None:
            from vins_lerobot.memory import check_fits

            # M's and V's activations for every candidate of a batch of SEARCH_BATCH states, a few layers alive at once
            check_fits(f"a search of n_candidates={self.n_candidates} (hidden_dim={self.hidden_dim})",
                       4.0 * SEARCH_BATCH * self.n_candidates * self.hidden_dim * max(self.search_horizon, 1),
                       "lower n_candidates")
        if self.search_action_names == []:
            raise ValueError("search_action_names must name some action dims (None: all of them), got []")
        self.check_search_action_names()
        if not (self.value_lr > 0 and self.model_lr > 0):
            raise ValueError(f"value_lr and model_lr must be > 0, got {self.value_lr} and {self.model_lr}")
        if not self.search_margin >= 0:
            raise ValueError(f"search_margin must be >= 0, got {self.search_margin}")
        if self.search not in SEARCH_MODES:
            raise ValueError(f"search must be one of {SEARCH_MODES}, got {self.search!r}")
        if self.search_holdout is not None and not 0 <= self.search_holdout < 1:
            raise ValueError(f"search_holdout must be a share of episodes in [0, 1), got {self.search_holdout}")
        if self.search_horizon < 1:
            raise ValueError(f"search_horizon must be >= 1 (1: the paper's one-step search), got {self.search_horizon}")
        if min(self.alpha, self.perturb_sigma, self.ns_lambda, self.ns_mu, self.mc_value_weight,
               self.action_ns_margin) < 0:
            raise ValueError("alpha, perturb_sigma, ns_lambda, ns_mu, mc_value_weight and action_ns_margin must be >= 0")
        if self.action_ns_margin > 0 and self.alpha <= 0:
            raise ValueError("action_ns_margin draws its negatives at the search radius: it needs alpha > 0")
        if self.ns_anchor not in NS_ANCHORS:
            raise ValueError(f"ns_anchor must be one of {NS_ANCHORS}, got {self.ns_anchor!r}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.horizon is not None and self.horizon < 1:
            raise ValueError(f"horizon must be >= 1 step, got {self.horizon}")
        if self.reward not in REWARD_SOURCES:
            raise ValueError(f"reward must be one of {REWARD_SOURCES}, got {self.reward!r}")
        if self.reward_range is not None and (len(self.reward_range) != 2 or not
                                              self.reward_range[0] <= self.reward_range[1]):
            raise ValueError(f"reward_range must be [r_min, r_max] with r_min <= r_max, got {self.reward_range}")
        if not 0 <= self.gamma <= 1:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma}")
