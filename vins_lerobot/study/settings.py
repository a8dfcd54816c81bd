"""What the study compares, and how hard: its datasets and regimes, the methods built on each trained variant,
the paper's numbers, the perturbation points, the peers, and the profiles (seeds, episodes, training steps)."""

from __future__ import annotations

from dataclasses import dataclass

REGIMES = {"clean": 0.0, "noisy": 0.2}  # noise std on the executed demo actions
PAPER_DATASETS = [("reach", 10), ("pick", 100), ("pick", 200), ("push", 100), ("push", 200)]
TASK_TITLES = {"reach": "Reach", "pick": "Pick", "push": "Push"}
VARIANTS = {  # what is trained: policy type and config fields
    "bc": ("bc", {}),
    "vins": ("vins", {}),
    "vins_no_ns": ("vins", {"negative_sampling": False}),
}
# Every row but "VINS" measures the search itself, so it searches whatever search=auto chose for the checkpoint.
SEARCH = {"search": "on"}
# method -> (variant, eval-time overrides, oracle model); "K_ORACLE" is replaced by the profile's value.
METHODS = {
    "BC": ("bc", {}, False),
    "VINS": ("vins", {}, False),
    # The paper's induced policy on the default's checkpoint: what search=auto kept or refused.
    "VINS, search always on": ("vins", SEARCH, False),
    "VINS w/o BC (a0 = 0)": ("vins", {**SEARCH, "use_bc_prior": False, "alpha": 1.0}, False),
    "VINS w/ oracle model w/o BC": ("vins", {**SEARCH, "use_bc_prior": False, "alpha": 1.0, "n_candidates": "K_ORACLE"},
                                    True),
    "VINS w/ oracle model": ("vins", {**SEARCH, "n_candidates": "K_ORACLE"}, True),
    "VINS w/o negative sampling": ("vins_no_ns", {}, False),
    # Beyond the paper: a0 is kept unless a candidate's V beats it by 0.1 step (chosen on validation seeds,
    # docs/evaluation-and-study.md: the plain argmax leaves the goal once reached where BC is near perfect).
    "VINS, search margin 0.1": ("vins", {**SEARCH, "search_margin": 0.1}, False),
}
# The study's part of the Meta-World jobs (study/metaworld.py), and their task names' prefix
METAWORLD_PART = "metaworld"

# Meta-World (study/metaworld.py): the default VINS (search=auto) and its ablation without negative sampling, against
# the search the default used to take everywhere (search=on, trained and validated with the paper's k = 200 and
# acting with the preset's k = 50) and the paper-literal VINS (its value losses unbounded, k = 200, always searching).
# The k's are presets.py's METAWORLD_N_CANDIDATES and DEFAULT_N_CANDIDATES, spelled out (a test checks they agree):
# importing the policies here would load LeRobot before reproduce.py can refuse a bad flag.
METAWORLD_SEARCH_ALWAYS = "VINS, search always on"
METAWORLD_SEARCH_ALWAYS_200 = "VINS, search always on, k = 200"  # the paper's k, on the same checkpoints
METAWORLD_PAPER = "VINS (paper)"
METAWORLD_EXTRA_VARIANTS = {
    "vins_always": ("vins", {**SEARCH, "n_candidates": 200}),
    "vins_paper": ("vins", {**SEARCH, "n_candidates": 200, "clip_targets": False, "mc_value_weight": 0.0}),
}
METAWORLD_EXTRA_METHODS = {METAWORLD_SEARCH_ALWAYS: ("vins_always", {"n_candidates": 50}, False),
                           METAWORLD_SEARCH_ALWAYS_200: ("vins_always", {}, False),
                           METAWORLD_PAPER: ("vins_paper", {}, False)}
TABLE1_METHODS = ["BC", "VINS"]
MARGIN_METHOD = "VINS, search margin 0.1"
SEARCH_ALWAYS_METHOD = "VINS, search always on"
PAPER = {  # success %, mean and std over 10 seeds (Luo et al. 2020, Tables 1-2)
    "BC": {"reach_10": (98.6, 0.1), "pick_100": (66.8, 1.1), "pick_200": (82.0, 0.8), "push_100": (37.3, 1.1), "push_200": (51.3, 0.6)},
    "VINS": {"reach_10": (99.3, 0.1), "pick_100": (75.7, 1.0), "pick_200": (84.0, 0.5), "push_100": (44.0, 1.5), "push_200": (55.2, 0.7)},
    "VINS w/o BC (a0 = 0)": {"pick_100": (28.5, 1.1), "pick_200": (43.6, 1.2), "push_100": (14.3, 0.5), "push_200": (24.9, 1.3)},
    "VINS w/ oracle model w/o BC": {"pick_100": (51.4, 1.4), "pick_200": (62.3, 1.1), "push_100": (40.7, 1.4), "push_200": (42.9, 1.3)},
    "VINS w/ oracle model": {"pick_100": (76.3, 1.4), "pick_200": (87.0, 0.7), "push_100": (48.7, 1.2), "push_200": (63.8, 1.3)},
    "VINS w/o negative sampling": {"pick_100": (48.5, 2.1), "pick_200": (71.6, 0.9), "push_100": (29.3, 1.2), "push_200": (38.7, 1.5)},
}


# Self-correction is tested on Push and Pick (the profile's demo count, both regimes) with these perturbations
# (eval/perturb.py; magnitudes in metres, zero being the unperturbed evaluation itself).
PERTURB_TASKS = ["push", "pick"]
PERTURBATIONS = [("gripper", 0.05), ("gripper", 0.1), ("gripper", 0.2), ("object", 0.03), ("object", 0.06),
                 ("object", 0.12)]
CURVE_TASKS = ["push", "pick"]  # the demo-count curves: these tasks at the profile's demo counts
CURVE_METHODS = ["BC", "VINS", "VINS w/o negative sampling"]
# The demo-count curves' points also evaluate the search margin (Pick's fix), where BC has room to be beaten.
DEMO_CURVE_METHODS = [*CURVE_METHODS, MARGIN_METHOD]
EXPERT = "Scripted expert"

# Peers (`pipelines/reproduce.py peers`): stock LeRobot policies trained on the same datasets by the same stopping
# rule, evaluated on the same seeds and perturbations as BC and VINS (whose study jobs they share); Pick 25 is the
# demo-count curves' point where BC has room (its jobs, and the peers' there, evaluate the curves' demo_trials).
PEER_DATASETS = [("push", 100), ("pick", 100), ("pick", 25)]
PEER_SEEDS = 3
# LeRobot's Diffusion Policy sized for a CPU: a two-level UNet (64, 128 channels, 0.8M parameters against the
# default's 250M) with kernel 3, DDIM with 10 denoising steps at inference (the default DDPM runs 100); the
# default horizon (16), observation steps (2) and executed steps (8). The goal (observation.environment_state) is
# min-max normalised as the state is (Diffusion's defaults leave that key out).
DIFFUSION_FIELDS = {
    "down_dims": (64, 128), "kernel_size": 3, "diffusion_step_embed_dim": 64, "noise_scheduler_type": "DDIM",
    "num_inference_steps": 10, "device": "cpu", "push_to_hub": False,
    "normalization_mapping": {"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX", "ACTION": "MIN_MAX"},
}
# IQL from torchrl (policies/iql), the offline-RL peer: a value function learnt from the same demonstrations, with
# the IQL paper's defaults (configuration_iql.py).
PEER_VARIANTS = {"diffusion": ("diffusion", DIFFUSION_FIELDS), "iql": ("iql", {})}  # variant -> (type, fields)
# Diffusion's batch, as in LeRobot's Diffusion examples (its UNet costs about 25x VINS's networks per sample).
PEER_BATCH_SIZES = {"diffusion": 64}
PEER_METHODS = {"Diffusion Policy": ("diffusion", {}, False), "IQL (torchrl)": ("iql", {}, False)}
# variant -> (the module it imports, how to install it): --peers checks these before any work
PEER_PACKAGES = {"diffusion": ("diffusers", "pip install 'lerobot[diffusion]==0.4.4'"),
                 "iql": ("torchrl", "pip install 'lerobot_policy_vins[peers]' (torchrl==0.13.3)")}


@dataclass
class Profile:
    seeds: int = 5  # training seeds per (dataset, method)
    trials: int = 500  # evaluation episodes per learned-model method and seed
    oracle_trials: int = 20  # evaluation episodes per oracle-model method and seed
    k_oracle: int = 16  # candidates scored by the simulator (about 1 ms each)
    steps: int = 20000  # training steps
    batch_size: int = 256
    eval_freq: int = 5000  # stopping rule: validate every eval_freq steps, keep the best (0: the last checkpoint)
    eval_episodes: int = 100  # validation episodes per point of the stopping rule
    perturb_demos: int = 100  # the Push and Pick datasets tested under perturbation
    perturb_seeds: int = 3  # training seeds (the first ones) also evaluated under every perturbation
    perturb_trials: int = 200  # episodes per perturbation point and seed
    demo_counts: tuple = (10, 25, 50)  # more points of the demo-count curves (100 and 200 are the tables')
    demo_seeds: int = 3  # training seeds per extra demo-count point
    demo_trials: int = 300  # evaluation episodes per extra demo-count point and seed

    def check(self) -> None:
        """A ValueError naming the problem before any work: every interval needs two seeds."""
        for name in ("seeds", "trials", "oracle_trials", "k_oracle", "steps", "batch_size", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name} must be >= 1, got {getattr(self, name)}")
        if self.seeds < 2:
            raise ValueError(f"--seeds {self.seeds}: a 95% interval over training seeds needs at least 2")
        if self.perturb_seeds and not 2 <= self.perturb_seeds <= self.seeds:
            raise ValueError(f"--perturb_seeds {self.perturb_seeds}: pick 0 (none) or 2..--seeds ({self.seeds})")
        if self.demo_counts and self.demo_seeds < 2:
            raise ValueError(f"--demo_seeds {self.demo_seeds}: a 95% interval over training seeds needs at least 2")
        if min(self.eval_freq, self.perturb_trials, self.demo_trials) < 0 or any(n < 1 for n in self.demo_counts):
            raise ValueError("--eval_freq, --perturb_trials, --demo_trials and --demo_counts must be positive")
        if self.eval_freq and self.steps % self.eval_freq:
            raise ValueError(f"--steps {self.steps} is not a multiple of --eval_freq {self.eval_freq}: the stopping"
                             " rule validates at the last step too")


STANDARD = Profile()
# The smoke-test profile: short training, the last checkpoint, few episodes.
QUICK = Profile(seeds=3, trials=100, steps=3000, eval_freq=0, perturb_seeds=2, perturb_trials=50,
                demo_counts=(10, 25, 50), demo_seeds=2, demo_trials=100)
FULL = Profile(seeds=10, trials=2000, oracle_trials=2000, k_oracle=64, perturb_seeds=10, perturb_trials=500,
               demo_seeds=10, demo_trials=2000)
PROFILES = {"quick": QUICK, "standard": STANDARD, "full": FULL}

# The diagnostic columns of the tables: how many training seeds the default's search=auto chose the search on, and its
# V through M's ranking accuracy on held-out expert frames, % (study/jobs.py: heldout_ranking).
SEARCHES = "VINS searches"
RANKING = "V(M) ranks expert > BC"
