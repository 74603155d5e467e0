"""The experiment grid's plan: which runs exist, what each one runs, and what a finished one holds.

A run is one learner x env x trajectory method x seed (:class:`Run`); blocks of runs are
:class:`Cells`; a :class:`Profile` lists the blocks of one grid, and :func:`build_runs` turns
a profile into its runs. Every Husky run trains with one of the single-file scripts in
``algos/`` at the paper's budget (150 episodes x 400 steps) and is then evaluated on
held-out terrain by ``examples/evaluate.py`` (100 test episodes, the paper's count); the
Ego-graph planner is evaluated on the same test episodes without training; PointMaze runs
train only (learning curves, as in the paper). The profile ``beyond-the-paper`` adds the round
on envs others wrote (:class:`BeyondCells`, group ``beyond``: ``examples/sb3_train.py`` or the
scripts with their budgets in samples, evaluated by ``examples/evaluate.py`` on any env) and
the Husky controls (docs/preregistration-beyond-the-paper.md).

A finished run's files must agree with its planned run: :func:`read_finished_run` says what
is wrong with them (a missing or unreadable file, or a name, learner, method, seed or env
that is another run's). The grid redoes such a run; the report leaves it out. Running the
plan is :mod:`cce_experiments.grid`'s; this module reads files but starts nothing, and
imports neither torch nor the execution machinery, so that the report can use it.

Example:
    >>> runs = build_runs("micro")
    >>> [run.name for run in runs]
    ['reinforce__HuskyEven__fixed-300__s0', 'reinforce__HuskyEven__cce__s0']
    >>> train = runs[1].commands[0]
    >>> train[train.index("--k0"):]
    ['--k0', '180', '--alpha', '3200']
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cce_experiments import ROOT, formats, paper
from cce_wrappers import schedule_for_horizon

RESULTS = ROOT / "results"

#: Tokens in :attr:`Run.commands`, replaced where the run executes
#: (:func:`cce_experiments.grid.resolve`): the Python that runs the scripts, the repository's
#: root (the driver's checkout, or a Ray worker's copy of it), the run's folder and the
#: folder of all runs (its parent).
PYTHON, ROOT_DIR, FOLDER, RUNS_DIR = "{python}", "{root}", "{folder}", "{runs}"

# The paper's baselines and CCE (Table II of its appendix). Max-entropy coefficient: the
# paper gives none; 0.01 is the usual choice for a Gaussian policy's entropy bonus.
MAX_ENTROPY_COEF = 0.01


def cli_number(value: float) -> str:
    """A number as the grid writes it on a command line: ``180``, ``3200``, ``1e-4``, ``0.01``.

    >>> [cli_number(v) for v in (180, 3200, 1e-4, 5e-4, 0.01, 50_000)]
    ['180', '3200', '1e-4', '5e-4', '0.01', '50000']
    """
    if isinstance(value, int):
        return str(value)
    if 0 < abs(value) < 1e-3:  # 1e-4, as the paper writes it, not 0.0001
        mantissa, exponent = f"{value:.0e}".split("e")
        text = f"{mantissa}e{int(exponent)}"
        if float(text) == value:
            return text
    return f"{value:g}"


def fixed_method(length: int) -> list[str]:
    """The flags of a fixed trajectory length K."""
    return ["--trajectory", "fixed", "--fixed-length", str(length)]


def trajectory_methods(short: int, long: int) -> dict[str, list[str]]:
    """The paper's four trajectory schemes: fixed short, fixed long, fixed long + max
    entropy, and CCE (its k0 and alpha are added per env)."""
    return {f"fixed-{short}": fixed_method(short), f"fixed-{long}": fixed_method(long),
            f"fixed-{long}-maxent": [*fixed_method(long), "--ent-coef", str(MAX_ENTROPY_COEF)],
            "cce": ["--trajectory", "cce"]}


def short_env(env_id: str) -> str:
    """``cce/HuskyEvenArrival-v0`` -> ``HuskyEvenArrival`` (as run names write it)."""
    return env_id.split("/")[-1].removesuffix("-v0")


def husky_env_k0(env_id: str) -> int:
    """CCE's k0 for a Husky id: the paper's per terrain, whichever the reward."""
    return paper.HUSKY_K0[short_env(env_id).removesuffix("Arrival")]


HUSKY_METHODS = trajectory_methods(*paper.HUSKY_FIXED_LENGTHS)
# Each terrain under the arrival reward (the grid's main cells: the paper's reward pays more
# for parking half-way than for arriving, docs/deviations.md) and the paper's reward (a
# control).
ARRIVAL_ENVS = ("cce/HuskyEvenArrival-v0", "cce/HuskyUnevenArrival-v0")
PAPER_REWARD_ENVS = ("cce/HuskyEven-v0", "cce/HuskyUneven-v0")
# The paper's Husky settings (:mod:`cce_experiments.paper`): the scripts' defaults are chosen
# to work on a user's own env, so the grid passes the paper's explicitly. CCE measures the
# entropy from 0 (eq. 5 exactly). REINFORCE's estimator is reward-to-go, not eq. 2: the
# arrival reward pays at the goal only, which eq. 2 cannot credit, and at lr 1e-4 eq. 2
# moved K_c by < 10 steps in 150 episodes where reward-to-go moved it by 40-100 (README,
# "Learning evidence").
PAPER_NETWORK = ["--hidden-sizes", *map(str, paper.NETWORK), "--activation", paper.ACTIVATION]
HUSKY_PAPER_FLAGS = {
    # The grid's REINFORCE cells began before the script's trust region and unscaled
    # advantages (now its defaults); they keep the update they began with, so that all seeds of
    # a cell run one algorithm.
    "reinforce": [*PAPER_NETWORK, "--estimator", "reward-to-go", "--entropy-floor", "0",
                  "--norm-adv", "running", "--max-kl", "0"],
    "ppo": [*PAPER_NETWORK, "--entropy-floor", "0"],
    "sac": [*PAPER_NETWORK, "--batch-size", "256", "--q-lr", "3e-4", "--buffer-trajectories",
            "10", "--noise-color", "0", "--entropy-backup"],  # standard SAC (algos/sac.py)
}
#: The learner that is algos/reinforce.py at its own defaults (chosen on the learning suite,
#: never on the grid's cells: reward-to-go, trust region, advantages in reward units, a
#: critic fitted on a buffer, 64-64 tanh, lr 1e-3), with the paper's k0, alpha, T and budget
#: passed as for the rest. The key is stored data: run folders are named with it.
SCRIPT_DEFAULTS_LEARNER = "reinforce-defaults"
#: The learners of the Husky grid: a name -> the script it runs and its flags (learning rate
#: first). The paper's three run at the paper's settings.
LEARNERS: dict[str, tuple[str, list[str]]] = {
    algo: (algo, ["--learning-rate", cli_number(paper.LEARNING_RATE[algo]), *flags])
    for algo, flags in HUSKY_PAPER_FLAGS.items()
} | {SCRIPT_DEFAULTS_LEARNER: ("reinforce", [])}
#: The planner evaluated beside the learners (no training).
PLANNER = "ego-graph"

# Beyond the paper's four methods: K = T (one update per episode: CCE's limit once K_c
# reaches T) and CCE at alphas smaller than the paper's 3200.
FIXED_T_METHOD = f"fixed-{paper.HUSKY_T}"
FIXED_T_METHODS = {FIXED_T_METHOD: fixed_method(paper.HUSKY_T)}
ALPHA_SWEEP = (400, 800, 1600)
ALPHA_SWEEP_METHODS = {f"cce-alpha{alpha}": ["--trajectory", "cce"] for alpha in ALPHA_SWEEP}
# The controls of the round beyond the paper: K = 180, the length CCE's K_c kept at alpha 400
# (a shorter fixed K, or confidence control?), and random K, MAC's K = 2**J (does the entropy
# signal matter, or only that K varies?). Both in the paper's Algorithm 1, as the grid's cells.
RANDOM_METHOD = "random"
RANDOM_FLAGS = ["--trajectory", "random", "--random-law", "geometric"]
HUSKY_CONTROL_METHODS = {"fixed-180": fixed_method(180), RANDOM_METHOD: RANDOM_FLAGS}
ALL_HUSKY_METHODS = HUSKY_METHODS | FIXED_T_METHODS | ALPHA_SWEEP_METHODS | HUSKY_CONTROL_METHODS


def cce_alpha(method: str) -> int | None:
    """The alpha of a CCE method (``cce``: the paper's; ``cce-alpha400``: 400), else None.

    >>> cce_alpha("cce"), cce_alpha("cce-alpha800"), cce_alpha("fixed-400")
    (3200, 800, None)
    """
    if method == "cce":
        return paper.ALPHA
    if method.startswith("cce-alpha"):
        return int(method.removeprefix("cce-alpha"))
    return None


POINTMAZE_METHODS = trajectory_methods(*paper.POINTMAZE_FIXED_LENGTHS)
# The paper does not state PointMaze's episode count; these fit the quick profile's time.
POINTMAZE_EPISODES = {"cce/PointMazeMedium-v0": 100, "cce/PointMazeLarge-v0": 30}
# PointMaze: lr 0.01 and a 256-256 Gaussian policy (paper appendix). The reward is 1 at the
# goal only, so REINFORCE needs the reward-to-go estimator: eq. 2 credits an action with its
# own immediate reward, which is 0 for every action but the last.
POINTMAZE_FLAGS = ["--learning-rate", cli_number(paper.POINTMAZE_LEARNING_RATE),
                   "--hidden-sizes", *map(str, paper.POINTMAZE_NETWORK),
                   "--estimator", "reward-to-go"]
# The candidates for REINFORCE's PointMaze settings (all algos/reinforce.py): the grid's
# first (above, on the script's trust region, which learned almost nothing on Medium), the
# same without the trust region, and the script's defaults (the learning suite's). One of
# them is chosen on UMaze only (the pointmaze-selection profile, examples/select_pointmaze.py),
# never on Medium or Large.
POINTMAZE_LEARNERS: dict[str, list[str]] = {
    "reinforce": POINTMAZE_FLAGS,
    "reinforce-no-trust-region": [*POINTMAZE_FLAGS, "--max-kl", "0"],
    SCRIPT_DEFAULTS_LEARNER: [],
}
POINTMAZE_SELECTION_ENV = "cce/PointMazeUMaze-v0"
POINTMAZE_SELECTION_METHOD = f"fixed-{paper.POINTMAZE_FIXED_LENGTHS[0]}"
POINTMAZE_SELECTION_EPISODES = 100
POINTMAZE_SELECTION_SEEDS = 5


@dataclass(frozen=True)
class Run:
    """One cell of the grid: the commands that produce its folder."""

    name: str
    group: str  # "husky", "pointmaze" (what report.py draws for it) or "beyond"
    algo: str  # the learner: a key of LEARNERS or POINTMAZE_LEARNERS, or PLANNER
    env_id: str
    method: str
    seed: int
    folder: Path
    commands: list[list[str]] = field(hash=False)


@dataclass(frozen=True)
class Cells:
    """A pre-registered block of runs: one learner on one env, these methods x seeds
    (written before any of them ran; none is added after looking at results)."""

    learner: str  # a key of LEARNERS (Husky) or POINTMAZE_LEARNERS (PointMaze)
    env_id: str
    methods: tuple[str, ...]  # keys of ALL_HUSKY_METHODS (Husky) or POINTMAZE_METHODS
    seeds: tuple[int, ...]


# The cells added to the paper's grid, pre-registered (docs/preregistration-round3.md)
# before any of them ran.
_PAPER_FOUR = tuple(HUSKY_METHODS)
_TEN_SEEDS = tuple(range(10))
# REINFORCE at the script's defaults (the REINFORCE that learns) x the paper's four methods
# and K = T, both terrains.
SCRIPT_DEFAULTS_CELLS = tuple(
    Cells(SCRIPT_DEFAULTS_LEARNER, env_id, (*_PAPER_FOUR, FIXED_T_METHOD), _TEN_SEEDS)
    for env_id in ARRIVAL_ENVS)
# K = T for PPO on both terrains (20 seeds on uneven, as every PPO method there).
FIXED_T_CELLS = (
    Cells("ppo", "cce/HuskyEvenArrival-v0", (FIXED_T_METHOD,), _TEN_SEEDS),
    Cells("ppo", "cce/HuskyUnevenArrival-v0", (FIXED_T_METHOD,), tuple(range(20))),
)
# PPO on uneven terrain at 20 seeds in the paper's four methods: seeds 10-19 beside the
# grid's 0-9.
PPO_UNEVEN_SEEDS_10_TO_19_CELLS = (
    Cells("ppo", "cce/HuskyUnevenArrival-v0", _PAPER_FOUR, tuple(range(10, 20))),
)
_SWEEP = tuple(ALPHA_SWEEP_METHODS)
# CCE at the smaller alphas: PPO on uneven terrain, REINFORCE (script defaults) on even.
ALPHA_SWEEP_CELLS = (
    Cells("ppo", "cce/HuskyUnevenArrival-v0", _SWEEP, _TEN_SEEDS),
    Cells(SCRIPT_DEFAULTS_LEARNER, "cce/HuskyEvenArrival-v0", _SWEEP, _TEN_SEEDS),
)
PREREGISTERED_HUSKY_CELLS = (*SCRIPT_DEFAULTS_CELLS, *FIXED_T_CELLS,
                             *PPO_UNEVEN_SEEDS_10_TO_19_CELLS, *ALPHA_SWEEP_CELLS)

# The PointMaze setting chosen on UMaze (docs/pointmaze_selection.md, by the pre-registered
# rule) x Medium and Large x the paper's four methods x 5 seeds.
POINTMAZE_CHOSEN = SCRIPT_DEFAULTS_LEARNER
CHOSEN_POINTMAZE_CELLS = tuple(
    Cells(POINTMAZE_CHOSEN, env_id, tuple(POINTMAZE_METHODS), tuple(range(paper.POINTMAZE_SEEDS)))
    for env_id in ("cce/PointMazeMedium-v0", "cce/PointMazeLarge-v0"))


# -- the round beyond the paper's tasks (docs/preregistration-beyond-the-paper.md) -----------
#: The profile of the round, and the group of its runs on envs other than the Husky (its Husky
#: controls are ``husky`` runs, :data:`HUSKY_CONTROL_CELLS`).
BEYOND_PROFILE = "beyond-the-paper"
BEYOND_GROUP = "beyond"


@dataclass(frozen=True)
class Published:
    """A score another project published for an env: what the round's fixed K is set beside,
    and the level of "samples to the published score"."""

    score: float
    spread: float | None  # the +- the source gives (None: none given)
    samples: int  # the training samples it was reached at
    source: str


@dataclass(frozen=True)
class BeyondEnv:
    """An env of the round: its id, budget, evaluation, and what the learners need for it."""

    env_id: str
    short: str  # its name in run names and on the page
    horizon: int  # T, the episode step limit (k0 and alpha by the project's rule from it)
    budget: tuple[str, int]  # the flag and its value: ("--total-timesteps", 100_000)
    eval_episodes: int  # of the final deterministic evaluation (0: training metrics only)
    metric: str  # the primary outcome: a key of eval.json's metrics, or a training metric
    flags: tuple[str, ...] = ()  # what the scripts of algos/ need to train on it
    published: Mapping[str, Published] = field(default_factory=dict)  # by algorithm family
    schedule: tuple[int, int] | None = None  # (k0, alpha); None: schedule_for_horizon(T)
    note: str = ""

    def k0_alpha(self) -> tuple[int, int]:
        """CCE's (k0, alpha): the registered ones, else the project's rule from T."""
        if self.schedule is not None:
            return self.schedule
        k0, alpha = schedule_for_horizon(self.horizon)
        return k0, int(alpha)


_ZOO = "SB3 zoo (rl-baselines3-zoo benchmark.md: one trained agent, deterministic evaluation)"
BEYOND_ENVS: dict[str, BeyondEnv] = {env.short: env for env in (
    BeyondEnv("cce/DoorKey5x5Flat-v0", "DoorKey5x5", 250, ("--total-timesteps", 100_000), 50,
              "mean_return",
              published={"ppo": Published(0.964, None, 100_000, "SB3 zoo's published PPO "
                                          "agent (8 envs, n_steps 128)")},
              note="MiniGrid-DoorKey-5x5-v0 in MiniGrid's FlatObsWrapper, as the zoo trains "
                   "it; discrete actions; the return is 1 - 0.9 t / 250 at the goal"),
    BeyondEnv("MountainCarContinuous-v0", "MountainCarContinuous", 999,
              ("--total-timesteps", 20_000), 20, "mean_return",
              published={"ppo": Published(88.3, 2.6, 20_000, _ZOO),
                         "sac": Published(94.7, 1.1, 50_000, _ZOO)}),
    BeyondEnv("gymnasium_robotics:PointMaze_UMaze-v3", "PointMazeUMaze", 300,
              ("--total-timesteps", 30_000), 50, "success_rate",
              flags=("--flatten-obs", "--success-key", "success", "--env-kwargs",
                     '{"continuing_task": false}'),
              note="gymnasium-robotics' sparse reward (1 at the goal); continuing_task=False: "
                   "the goal ends the episode. No published number for it"),
    BeyondEnv("shimmy:dm_control/cartpole-swingup_sparse-v0", "CartpoleSwingupSparse", 1000,
              ("--total-timesteps", 500_000), 10, "mean_return",
              flags=("--flatten-obs", "--max-episode-steps", "1000"),
              published={"ppo": Published(51.3, 58.4, 1_000_000, "CleanRL's PPO "
                                          "(ppo_continuous_action.py), 10 seeds")},
              note="DeepMind Control through Shimmy: 1000-step episodes the env ends itself"),
    BeyondEnv("cce/GridWorld5x5-v0", "GridWorld5x5", 200,
              ("--total-episodes", paper.GRIDWORLD_EPISODES), 0, "reward_rate_last",
              schedule=(paper.GRIDWORLD_K0, paper.GRIDWORLD_ALPHA),
              note="the paper's actor-critic gridworld (cce_envs.gridworld); k0 and alpha "
                   "the authors' code's"),
)}


@dataclass(frozen=True)
class BeyondLearner:
    """A learner of the round: the command that trains it and its flags ("ours at their
    defaults": none; the zoo's settings are ``examples/sb3_train.py``'s own)."""

    command: tuple[str, ...]  # after the Python
    family: str  # "ppo", "sac" or "actor-critic": which published score it stands beside
    flags: tuple[str, ...] = ()
    sb3: bool = False  # examples/sb3_train.py (its --method flags and its own evaluation)

    @property
    def script(self) -> str:
        """The ``algo`` its ``summary.json`` names: ``ppo``, ``sb3-ppo``, ``actor_critic``."""
        if self.sb3:
            return f"sb3-{self.command[self.command.index('--algo') + 1]}"
        return self.command[-1].removeprefix("algos.")


# CleanRL's ppo_continuous_action.py settings in algos/ppo.py (its docstring), the rollouts
# spanning episodes as CleanRL's do: the settings CleanRL's published DMC score was reached at.
CLEANRL_PPO_FLAGS = ("--hidden-sizes", "64", "64", "--activation", "tanh", "--learning-rate",
                     "3e-4", "--anneal-lr", "--minibatch-size", "64", "--update-epochs", "10",
                     "--normalize-obs", "--normalize-reward", "--clip-vloss", "--norm-adv",
                     "minibatch", "--no-skip-no-signal", "--policy-std", "parameter",
                     "--init-log-std", "0")
SB3_TRAIN = (f"{ROOT_DIR}/examples/sb3_train.py",)
BEYOND_LEARNERS: dict[str, BeyondLearner] = {
    "sb3-ppo": BeyondLearner((*SB3_TRAIN, "--algo", "ppo"), "ppo", sb3=True),
    "sb3-sac": BeyondLearner((*SB3_TRAIN, "--algo", "sac"), "sac", sb3=True),
    "ppo": BeyondLearner(("-m", "algos.ppo"), "ppo"),
    "ppo-8-envs": BeyondLearner(("-m", "algos.ppo"), "ppo", flags=("--num-envs", "8")),
    "ppo-cleanrl-settings": BeyondLearner(("-m", "algos.ppo"), "ppo", flags=CLEANRL_PPO_FLAGS),
    "sac": BeyondLearner(("-m", "algos.sac"), "sac"),
    "actor-critic": BeyondLearner(("-m", "algos.actor_critic"), "actor-critic"),
}


@dataclass(frozen=True)
class BeyondCells:
    """A pre-registered block of the round: one learner on one env (a key of
    :data:`BEYOND_ENVS`), these methods x seeds. A method is ``cce``, ``random`` (MAC's
    geometric K), ``fixed-<K>`` or ``fixed-<K>-maxent`` (the entropy bonus)."""

    learner: str
    env: str
    methods: tuple[str, ...]
    seeds: tuple[int, ...]
    budget: int | None = None  # the budget flag's value; None: the env's

    def budget_flag(self) -> tuple[str, int]:
        """The budget flag and its value for this block's runs (its own, else the env's)."""
        flag, value = BEYOND_ENVS[self.env].budget
        return flag, value if self.budget is None else self.budget


def usual_methods(k: int) -> tuple[str, ...]:
    """CCE, the learner's usual fixed K, random K and fixed K with an entropy bonus."""
    return ("cce", f"fixed-{k}", RANDOM_METHOD, f"fixed-{k}-maxent")


def _fixed_length(method: str) -> int | None:
    """K of ``fixed-<K>`` and ``fixed-<K>-maxent``, else None.

    >>> _fixed_length("fixed-128-maxent"), _fixed_length("cce")
    (128, None)
    """
    if not method.startswith("fixed-"):
        return None
    return int(method.removeprefix("fixed-").removesuffix("-maxent"))


def beyond_method_flags(learner: BeyondLearner, env: BeyondEnv, method: str) -> list[str]:
    """The command-line flags of ``method`` for ``learner`` on ``env``: the trajectory
    scheme, and for our scripts the spanning mode (a boundary only every K steps, as the
    published baselines collect their rollouts).

    >>> beyond_method_flags(BEYOND_LEARNERS["sb3-ppo"], BEYOND_ENVS["DoorKey5x5"], "cce")
    ['--method', 'cce', '--k0', '25', '--alpha', '500']
    >>> beyond_method_flags(BEYOND_LEARNERS["sac"], BEYOND_ENVS["MountainCarContinuous"],
    ...                     "fixed-1-maxent")[:5]
    ['--trajectory', 'fixed', '--fixed-length', '1', '--ent-coef']
    """
    k0, alpha = env.k0_alpha()
    k = _fixed_length(method)
    if learner.sb3:
        if method == "cce":
            return ["--method", "cce", "--k0", str(k0), "--alpha", str(alpha)]
        if method == RANDOM_METHOD:
            return ["--method", "random", "--random-law", "geometric"]
        maxent = method.endswith("-maxent")
        return ["--method", "fixed-maxent" if maxent else "fixed", "--fixed-length", str(k),
                *(["--ent-bonus", cli_number(MAX_ENTROPY_COEF)] if maxent else [])]
    if method == "cce":
        scheme = ["--trajectory", "cce", "--k0", str(k0), "--alpha", str(alpha)]
    elif method == RANDOM_METHOD:
        scheme = list(RANDOM_FLAGS)
    else:
        scheme = fixed_method(k) + (["--ent-coef", cli_number(MAX_ENTROPY_COEF)]
                                    if method.endswith("-maxent") else [])
    return [*scheme, "--no-boundary-at-episode-end"]


def beyond_trajectory_settings(env_id: str, method: str) -> dict[str, Any]:
    """What ``summary.json``'s arguments say of a method of the round (as
    :func:`trajectory_settings`)."""
    env = next((e for e in BEYOND_ENVS.values() if e.env_id == env_id), None)
    k = _fixed_length(method)
    if k is not None:
        return {"trajectory": "fixed", "fixed_length": k}
    if method == RANDOM_METHOD:
        return {"trajectory": "random"}
    if method == "cce" and env is not None:
        k0, alpha = env.k0_alpha()
        return {"trajectory": "cce", "k0": k0, "alpha": alpha}
    return {}


_TEN, _FIVE = tuple(range(10)), tuple(range(5))
#: The round's cells on envs nobody here wrote and on the paper's gridworld.
BEYOND_CELLS: tuple[BeyondCells, ...] = (
    # MiniGrid DoorKey 5x5: the zoo's PPO (8 envs, n_steps 128) and ours with 8 envs.
    BeyondCells("sb3-ppo", "DoorKey5x5", usual_methods(128), _TEN),
    BeyondCells("ppo-8-envs", "DoorKey5x5", usual_methods(128), _TEN),
    # MountainCarContinuous: PPO (the zoo's n_steps 8; ours CleanRL's 2048), SAC (the zoo's
    # train_freq 32; ours one update per step) at 5 seeds.
    BeyondCells("sb3-ppo", "MountainCarContinuous", usual_methods(8), _TEN),
    BeyondCells("ppo", "MountainCarContinuous", usual_methods(2048), _TEN),
    BeyondCells("sb3-sac", "MountainCarContinuous", usual_methods(32), _FIVE, budget=50_000),
    BeyondCells("sac", "MountainCarContinuous", usual_methods(1), _FIVE, budget=50_000),
    # PointMaze UMaze, sparse: ours.
    BeyondCells("ppo", "PointMazeUMaze", usual_methods(2048), _TEN),
    BeyondCells("sac", "PointMazeUMaze", usual_methods(1), _FIVE),
    # DeepMind Control cartpole swing-up, sparse: CCE and CleanRL's settings' fixed K.
    BeyondCells("ppo-cleanrl-settings", "CartpoleSwingupSparse", ("cce", "fixed-2048"), _FIVE),
    # The paper's gridworld: CCE (k0 4, alpha 20) against fixed 4, fixed 20 and MAC.
    BeyondCells("actor-critic", "GridWorld5x5",
                ("cce", f"fixed-{paper.GRIDWORLD_K0}", f"fixed-{paper.GRIDWORLD_ALPHA}",
                 RANDOM_METHOD), _TEN),
)
#: The round's Husky controls, beside the committed grid's cells (results/full): fixed 180
#: for REINFORCE at the script's defaults on both terrains, random K on uneven terrain.
HUSKY_CONTROL_CELLS = (
    *(Cells(SCRIPT_DEFAULTS_LEARNER, env_id, ("fixed-180",), _TEN_SEEDS)
      for env_id in ARRIVAL_ENVS),
    Cells(SCRIPT_DEFAULTS_LEARNER, "cce/HuskyUnevenArrival-v0", (RANDOM_METHOD,), _TEN_SEEDS),
    Cells("ppo", "cce/HuskyUnevenArrival-v0", (RANDOM_METHOD,), _TEN_SEEDS),
)


def beyond_runs(cells: Iterable[BeyondCells], runs_root: Path) -> list[Run]:
    """The runs of the round's :class:`BeyondCells` (folders under ``runs_root``)."""
    runs = []
    for block in cells:
        learner, env = BEYOND_LEARNERS[block.learner], BEYOND_ENVS[block.env]
        for method, seed in itertools.product(block.methods, block.seeds):
            name = f"{block.learner}__{env.short}__{method}__s{seed}"
            flag, budget = block.budget_flag()
            train = [PYTHON, *learner.command, "--env-id", env.env_id, "--seed", str(seed),
                     flag, str(budget), "--output-dir", RUNS_DIR,
                     "--run-name", name, *learner.flags]
            if learner.sb3:  # the zoo's settings; its own evaluation, from 10000 + seed
                train += ["--eval-episodes", str(env.eval_episodes),
                          "--eval-seed", str(evaluation_seed(seed))]
            else:
                train += [*env.flags, "--no-progress",
                          *(["--save-model"] if env.eval_episodes else [])]
            commands = [[*train, *beyond_method_flags(learner, env, method)]]
            if env.eval_episodes and not learner.sb3:
                commands.append([PYTHON, f"{ROOT_DIR}/examples/evaluate.py", "--run-dir",
                                 FOLDER, "--episodes", str(env.eval_episodes),
                                 "--seed", str(evaluation_seed(seed))])
            runs.append(Run(name, BEYOND_GROUP, block.learner, env.env_id, method, seed,
                            runs_root / name, commands))
    return runs


@dataclass(frozen=True)
class Profile:
    """One grid: its learners, envs, methods and seeds (:func:`build_runs` lists its runs)."""

    algos: tuple[str, ...]
    husky_envs: tuple[str, ...]
    seeds: int
    test_episodes: int
    algo_seeds: dict[str, int] | None = None  # per-algorithm seed counts (default: seeds)
    control_envs: tuple[str, ...] = ()  # the paper's reward: REINFORCE only, control_seeds
    control_seeds: int = 5
    husky_episodes: int = paper.EPISODES
    pointmaze_envs: tuple[str, ...] = ()
    pointmaze_seeds: int = paper.POINTMAZE_SEEDS
    pointmaze_episodes: dict[str, int] | None = None
    pointmaze_cells: tuple[Cells, ...] = ()  # further blocks (learners: POINTMAZE_LEARNERS)
    ego_graph: bool = True
    methods: tuple[str, ...] = tuple(HUSKY_METHODS)  # Husky trajectory methods to run
    learning_rate: str | None = None  # overrides the paper's per-algorithm learning rate
    cells: tuple[Cells, ...] = ()  # further pre-registered blocks of Husky runs
    beyond_cells: tuple[BeyondCells, ...] = ()  # the round beyond the paper's tasks


PROFILES: dict[str, Profile] = {
    # Two runs end to end in seconds: the grid runner's own test.
    "micro": Profile(algos=("reinforce",), husky_envs=("cce/HuskyEven-v0",), seeds=1,
                     test_episodes=2, husky_episodes=2, ego_graph=False,
                     methods=("fixed-300", "cce")),
    # Does the schedule matter once the entropy moves? At the paper's lr 1e-4 it hardly
    # does (K_c stays near k0); lr 1e-3 lets it.
    "diagnostic": Profile(algos=("reinforce",), husky_envs=("cce/HuskyEven-v0",), seeds=5,
                          test_episodes=100, ego_graph=False, methods=("fixed-300", "cce"),
                          learning_rate="1e-3"),
    "quick": Profile(algos=("reinforce",),
                     husky_envs=("cce/HuskyEven-v0", "cce/HuskyUneven-v0"), seeds=5,
                     test_episodes=100,
                     pointmaze_envs=("cce/PointMazeMedium-v0", "cce/PointMazeLarge-v0"),
                     pointmaze_episodes=POINTMAZE_EPISODES),
    # The replication: every algorithm under the arrival reward (10 seeds; SAC, ~40x the cost
    # of a REINFORCE run, 5), REINFORCE under the paper's reward as the control, and the
    # pre-registered cells above.
    "full": Profile(algos=("reinforce", "ppo", "sac"), husky_envs=ARRIVAL_ENVS, seeds=10,
                    algo_seeds={"sac": 5}, control_envs=PAPER_REWARD_ENVS, control_seeds=5,
                    test_episodes=100,
                    pointmaze_envs=("cce/PointMazeMedium-v0", "cce/PointMazeLarge-v0"),
                    pointmaze_episodes=POINTMAZE_EPISODES, cells=PREREGISTERED_HUSKY_CELLS,
                    pointmaze_cells=CHOSEN_POINTMAZE_CELLS),
    # REINFORCE's PointMaze settings, each at fixed 100 on UMaze only.
    "pointmaze-selection": Profile(
        algos=(), husky_envs=(), seeds=POINTMAZE_SELECTION_SEEDS, test_episodes=0,
        pointmaze_episodes={POINTMAZE_SELECTION_ENV: POINTMAZE_SELECTION_EPISODES},
        ego_graph=False, pointmaze_cells=tuple(
            Cells(learner, POINTMAZE_SELECTION_ENV, (POINTMAZE_SELECTION_METHOD,),
                  tuple(range(POINTMAZE_SELECTION_SEEDS))) for learner in POINTMAZE_LEARNERS)),
    # Beyond the paper's tasks: envs others wrote with their published numbers, the paper's
    # gridworld, and the Husky controls (docs/preregistration-beyond-the-paper.md).
    BEYOND_PROFILE: Profile(algos=(), husky_envs=(), seeds=0, test_episodes=100,
                            ego_graph=False, cells=HUSKY_CONTROL_CELLS,
                            beyond_cells=BEYOND_CELLS),
}


def evaluation_seed(seed: int) -> int:
    """Test episodes depend on the run's seed only: every method meets the same ones."""
    return 10_000 + seed


def trajectory_settings(group: str, env_id: str, method: str) -> dict[str, Any]:
    """What a run's training arguments say of its method: ``trajectory`` and
    ``fixed_length`` (fixed K), or ``trajectory``, ``k0`` and ``alpha`` (CCE); ``{}`` for a
    method the plan does not know.

    >>> trajectory_settings("husky", "cce/HuskyUnevenArrival-v0", "cce-alpha400")
    {'trajectory': 'cce', 'k0': 200, 'alpha': 400}
    >>> trajectory_settings("pointmaze", "cce/PointMazeLarge-v0", "fixed-280-maxent")
    {'trajectory': 'fixed', 'fixed_length': 280}
    """
    if group == BEYOND_GROUP:
        return beyond_trajectory_settings(env_id, method)
    methods = ALL_HUSKY_METHODS if group == "husky" else POINTMAZE_METHODS
    flags = methods.get(method)
    if flags is None:
        return {}
    if method == RANDOM_METHOD:
        return {"trajectory": "random"}
    if "--fixed-length" in flags:
        return {"trajectory": "fixed",
                "fixed_length": int(flags[flags.index("--fixed-length") + 1])}
    if group == "husky":
        return {"trajectory": "cce", "k0": husky_env_k0(env_id), "alpha": cce_alpha(method)}
    if env_id in paper.POINTMAZE_ALPHA:
        return {"trajectory": "cce", "k0": paper.POINTMAZE_K0,
                "alpha": paper.POINTMAZE_ALPHA[env_id]}
    return {"trajectory": "cce"}


def _schedule_flags(settings: dict[str, Any]) -> list[str]:
    """CCE's ``--k0`` and ``--alpha`` from :func:`trajectory_settings` (none for fixed K)."""
    if "alpha" not in settings:
        return []
    return ["--k0", cli_number(settings["k0"]), "--alpha", cli_number(settings["alpha"])]


def build_runs(profile_name: str, results: Path = RESULTS) -> list[Run]:
    """Every run of a profile, its folder under ``<results>/<profile>/runs/``."""
    profile = PROFILES[profile_name]
    runs_root = results / profile_name / "runs"
    python = PYTHON  # the command lines are resolved where they run
    runs = []
    cells = [(algo, env_id, (profile.algo_seeds or {}).get(algo, profile.seeds))
             for algo in profile.algos for env_id in profile.husky_envs]
    cells += [("reinforce", env_id, profile.control_seeds) for env_id in profile.control_envs]
    blocks = [Cells(algo, env_id, profile.methods, tuple(range(seeds)))
              for algo, env_id, seeds in cells] + list(profile.cells)
    for block in blocks:
        script, learner_flags = LEARNERS[block.learner]
        if profile.learning_rate is not None:  # e.g. the diagnostic profile's lr 1e-3
            learner_flags = ["--learning-rate", profile.learning_rate,
                             *learner_flags[2 if learner_flags[:1] == ["--learning-rate"]
                                            else 0:]]
        for method in block.methods:
            flags = ALL_HUSKY_METHODS[method]
            schedule = _schedule_flags(trajectory_settings("husky", block.env_id, method))
            for seed in block.seeds:
                name = f"{block.learner}__{short_env(block.env_id)}__{method}__s{seed}"
                train = [python, "-m", f"algos.{script}", "--env-id", block.env_id,
                         "--seed", str(seed), "--total-episodes", str(profile.husky_episodes),
                         *learner_flags[:2], "--save-model", "--output-dir", RUNS_DIR,
                         "--run-name", name, "--no-progress", *learner_flags[2:], *flags,
                         *schedule]
                evaluate = [python, f"{ROOT_DIR}/examples/evaluate.py",
                            "--run-dir", FOLDER, "--episodes",
                            str(profile.test_episodes), "--seed", str(evaluation_seed(seed))]
                runs.append(Run(name, "husky", block.learner, block.env_id, method, seed,
                                runs_root / name, [train, evaluate]))
    if profile.ego_graph:
        for env_id in profile.husky_envs:
            for seed in range(profile.seeds):
                name = f"{PLANNER}__{short_env(env_id)}__{PLANNER}__s{seed}"
                evaluate = [python, f"{ROOT_DIR}/examples/evaluate.py",
                            "--planner", PLANNER, "--env-id", env_id,
                            "--output-dir", FOLDER,
                            "--episodes", str(profile.test_episodes),
                            "--seed", str(evaluation_seed(seed))]
                runs.append(Run(name, "husky", PLANNER, env_id, PLANNER, seed,
                                runs_root / name, [evaluate]))
    maze_blocks = [Cells("reinforce", env_id, tuple(POINTMAZE_METHODS),
                         tuple(range(profile.pointmaze_seeds)))
                   for env_id in profile.pointmaze_envs] + list(profile.pointmaze_cells)
    for block in maze_blocks:
        episodes = (profile.pointmaze_episodes or {})[block.env_id]
        for method, seed in itertools.product(block.methods, block.seeds):
            name = f"{block.learner}__{short_env(block.env_id)}__{method}__s{seed}"
            train = [python, "-m", "algos.reinforce", "--env-id", block.env_id,
                     "--seed", str(seed), "--total-episodes", str(episodes),
                     "--output-dir", RUNS_DIR, "--run-name", name, "--no-progress",
                     *POINTMAZE_LEARNERS[block.learner], *POINTMAZE_METHODS[method],
                     *_schedule_flags(trajectory_settings("pointmaze", block.env_id, method))]
            runs.append(Run(name, "pointmaze", block.learner, block.env_id, method, seed,
                            runs_root / name, [train]))
    return runs + beyond_runs(profile.beyond_cells, runs_root)


def select_runs(runs: Iterable[Run], name_contains: str | None = None,
                learners: Iterable[str] | None = None,
                seeds: Iterable[int] | None = None) -> list[Run]:
    """The runs whose name contains ``name_contains``, whose learner is one of ``learners``
    and whose seed is one of ``seeds`` (``None``: any), in their order (reproduce.py's
    ``--only``, ``--algos`` and ``--seeds``)."""
    learners = None if learners is None else set(learners)
    seeds = None if seeds is None else set(seeds)
    return [run for run in runs
            if (name_contains is None or name_contains in run.name)
            and (learners is None or run.algo in learners)
            and (seeds is None or run.seed in seeds)]


# -- what a finished run holds ----------------------------------------------------------------
def training_script(run: Run) -> str | None:
    """The ``algos/`` script a run trains with (``"ppo"``), None for the planner or a learner
    the plan does not know."""
    if run.group == "pointmaze":
        return "reinforce" if run.algo in POINTMAZE_LEARNERS else None
    if run.group == BEYOND_GROUP:
        learner = BEYOND_LEARNERS.get(run.algo)
        return None if learner is None else learner.script
    return LEARNERS[run.algo][0] if run.algo in LEARNERS else None


def expected_outputs(run: Run) -> list[str]:
    """The files a finished ``run`` holds that the report reads: ``run.json``, and
    ``summary.json`` if it trains, ``eval.json`` if it evaluates (every Husky run)."""
    trains = run.algo != PLANNER
    evaluates = run.group == "husky" or (run.group == BEYOND_GROUP and any(
        env.env_id == run.env_id and env.eval_episodes for env in BEYOND_ENVS.values()))
    return (["run.json"] + (["summary.json"] if trains else [])
            + (["eval.json"] if evaluates else []))


def _disagreements(file: Mapping[str, Any], expected: Mapping[str, Any]) -> list[str]:
    """Each key of ``expected`` that ``file`` holds with another value. A key the file lacks
    is not compared (the readers of :mod:`~cce_experiments.formats` check what a file must
    hold); numbers compare by value (``3200.0`` is ``3200``)."""
    return [f"{key} is {file[key]!r}, but this folder's run has {value!r}"
            for key, value in expected.items()
            if key in file and value is not None and file[key] != value]


def _record_identity(run: Run) -> dict[str, Any]:
    return {"name": run.name, "group": run.group, "algo": run.algo, "env_id": run.env_id,
            "method": run.method, "seed": run.seed}


def _summary_identity(run: Run) -> tuple[dict[str, Any], dict[str, Any]]:
    """What ``summary.json`` must say of ``run``: its top-level fields and its ``args``."""
    settings = trajectory_settings(run.group, run.env_id, run.method)
    top = {"run_name": run.name, "algo": training_script(run), "env_id": run.env_id,
           "seed": run.seed, "trajectory": settings.pop("trajectory", None)}
    return top, settings


def _evaluation_identity(run: Run) -> dict[str, Any]:
    script = training_script(run)
    label = (formats.PLANNER_LABEL if run.algo == PLANNER
             else None if script is None else formats.policy_label(script, run.name))
    return {"env_id": run.env_id, "seed": evaluation_seed(run.seed), "policy": label}


@dataclass
class FinishedRun:
    """A finished run's files as read back (``None``: missing or unreadable), and what is
    wrong with them (``problems``: empty when every file reads and agrees with the plan)."""

    record: dict[str, Any] | None = None  # run.json
    summary: dict[str, Any] | None = None
    evaluation: dict[str, Any] | None = None  # eval.json
    problems: list[str] = field(default_factory=list)


_READERS: dict[str, tuple[str, Callable[[Path], dict[str, Any]]]] = {
    "run.json": ("record", formats.load_run_record),
    "summary.json": ("summary", formats.load_summary),
    "eval.json": ("evaluation", formats.load_evaluation),
}


def read_finished_run(run: Run, folder: Path | None = None) -> FinishedRun:
    """Read the files of a finished ``run`` (from ``folder``, default ``run.folder``) and
    check them against the plan.

    Each problem starts with the file it is about (``"summary.json: ..."``). A problem is
    a file of :func:`expected_outputs` that is missing or does not read back,
    or one that names another run: ``run.json``'s name, learner, group, env, method or seed,
    ``summary.json``'s run name, script, env, seed, trajectory scheme, fixed K or CCE's
    k0 and alpha, ``eval.json``'s env, test seed or policy. The command lines a run
    recorded are not compared: they name the interpreter and checkout that ran it.
    """
    folder = run.folder if folder is None else folder
    finished = FinishedRun()
    if folder.name != run.name:
        finished.problems.append(f"run.json: name is {run.name!r}, but its folder is named "
                                 f"{folder.name!r}")
    summary_top, summary_args = _summary_identity(run)
    expected = {"run.json": (_record_identity(run), {}),
                "summary.json": (summary_top, summary_args),
                "eval.json": (_evaluation_identity(run), {})}
    for name in expected_outputs(run):
        attribute, reader = _READERS[name]
        try:
            content = reader(folder)
        except FileNotFoundError:
            finished.problems.append(f"{name} is missing")
            continue
        except formats.UnreadableFileError as error:
            finished.problems.append(f"{name}: {error.reason}")
            continue
        top, args = expected[name]
        wrong = _disagreements(content, top) + _disagreements(content.get("args", {}), args)
        finished.problems += [f"{name}: {problem}" for problem in wrong]
        setattr(finished, attribute, content)
    return finished


def finished_run_problems(run: Run) -> list[str]:
    """What is wrong with the files of a ``done`` run (``[]``: every expected output is
    there, reads back and agrees with the plan; :func:`read_finished_run`)."""
    return read_finished_run(run).problems


def run_of_record(record: Mapping[str, Any], folder: Path) -> Run:
    """The run a ``run.json`` describes, for a folder outside any known plan (its commands
    are not needed to check its files)."""
    return Run(str(record["name"]), str(record["group"]), str(record["algo"]),
               str(record["env_id"]), str(record["method"]), int(record["seed"]), folder, [])

