"""The hyperparameter table: every name used by the CLI, the database and the reports.

Search spaces and validation are data here, not code paths. ``static`` settings decide shapes
(one compiled program per distinct static configuration); the others are traced float arrays, so
one compiled program trains a whole batch of configurations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

Kind = Literal["int", "float", "bool", "choice"]


@dataclass(frozen=True)
class HParamSpec:
    """One hyperparameter: its type, whether it is static, its valid range and its meaning.

    ``low``/``high`` bound valid values (inclusive unless ``low_open``/``high_open``).
    ``suites`` restricts a setting to tasks of those suites (None: every task); ``tasks``, to those
    tasks.
    """

    name: str
    kind: Kind
    static: bool
    default: Any
    help: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    suites: tuple[str, ...] | None = None
    tasks: tuple[str, ...] | None = (
        None  # restricts a setting to these tasks (None: every task of its suites)
    )

    def describe_range(self) -> str:
        if self.kind == "bool":
            return "true or false"
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        return f"{self.kind} in {lo}{self.low:g}, {self.high:g}{hi}"

    def parse(self, text: str) -> Any:
        """Parse a CLI string; raises ValueError naming the allowed values."""
        if self.kind == "bool":
            low = text.strip().lower()
            if low in ("true", "1", "yes", "on"):
                return True
            if low in ("false", "0", "no", "off"):
                return False
            raise ValueError(f"{self.name}={text!r} is not a boolean; allowed: true or false")
        if self.kind == "choice":
            return self.validate(text.strip())
        try:
            value = float(text)
        except ValueError:
            raise ValueError(
                f"{self.name}={text!r} is not a number; allowed: {self.describe_range()}"
            ) from None
        if self.kind == "int":
            if value != int(value):
                raise ValueError(
                    f"{self.name}={text!r} is not an integer; allowed: {self.describe_range()}"
                )
            value = int(value)
        return self.validate(value)

    def validate(self, value: Any) -> Any:
        """Return ``value`` converted to this spec's type, or raise ValueError."""
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"{self.name}={value!r} is not a boolean; allowed: true or false")
            return value
        if self.kind == "choice":
            if value not in self.choices:
                raise ValueError(
                    f"{self.name}={value!r} is not allowed; allowed: {self.describe_range()}"
                )
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(
                f"{self.name}={value!r} is not a number; allowed: {self.describe_range()}"
            )
        if self.kind == "int":
            if value != int(value):
                raise ValueError(
                    f"{self.name}={value!r} is not an integer; allowed: {self.describe_range()}"
                )
            value = int(value)
        else:
            value = float(value)
        bad_low = value <= self.low if self.low_open else value < self.low
        bad_high = value >= self.high if self.high_open else value > self.high
        if bad_low or bad_high or value != value:
            raise ValueError(
                f"{self.name}={value!r} is out of range; allowed: {self.describe_range()}"
            )
        return value


def _int(name: str, default: int, low: int, high: int, help: str) -> HParamSpec:
    return HParamSpec(name, "int", True, default, help, low, high)


def _float(name: str, default: float, low: float, high: float, help: str, **kw: Any) -> HParamSpec:
    return HParamSpec(name, "float", False, default, help, low, high, **kw)


# Defaults here are generic library defaults; tasks override them (studies.tasks) and
# `--hparams paper` replaces them with the paper's tuned values (studies.reference).
HPARAMS: tuple[HParamSpec, ...] = (
    # --- base PPO: shape-determining (static) ---
    _int("num_envs", 64, 1, 16384, "parallel environments per agent (paper sweep: 2^6..2^10)"),
    _int("rollout_length", 16, 1, 4096, "environment steps per rollout (paper sweep: 2^2..2^8)"),
    _int(
        "num_epochs", 4, 1, 256, "passes over each rollout in the inner loop (paper sweep: 1..16)"
    ),
    _int("num_minibatches", 4, 1, 4096, "minibatches per epoch (paper sweep: 2^0..2^6)"),
    # --- base PPO: traced floats ---
    _float(
        "actor_lr",
        3e-4,
        0.0,
        1.0,
        "actor Adam learning rate, annealed linearly to 0 (paper: 1e-5..1e-3)",
        low_open=True,
    ),
    _float(
        "critic_lr",
        3e-4,
        0.0,
        1.0,
        "critic Adam learning rate, annealed linearly to 0 (paper: 1e-5..1e-3)",
        low_open=True,
    ),
    _float("gamma", 0.99, 0.0, 1.0, "discount factor (paper sweep: 0.9..1.0)"),
    _float("gae_lambda", 0.95, 0.0, 1.0, "GAE lambda (paper sweep: 0..1)"),
    _float(
        "clip_eps",
        0.2,
        0.0,
        10.0,
        "PPO clip epsilon, also the value clip (paper sweep: 0.1..0.5)",
        low_open=True,
    ),
    _float(
        "max_grad_norm",
        0.5,
        0.0,
        1000.0,
        "global-norm gradient clipping (paper sweep: 0.1..5)",
        low_open=True,
    ),
    _float(
        "reward_scale",
        1.0,
        0.0,
        10000.0,
        "training rewards are multiplied by this (paper sweep: 0.1..100)",
        low_open=True,
    ),
    _float(
        "ent_coef",
        0.001,
        0.0,
        1.0,
        "entropy bonus coefficient (not swept; the paper's library default 0.001)",
    ),
    # The paper's library (Stoix ff_ppo: ``vf_coef: 1.0``) weights the value loss by 1 under its two
    # optimizers, where the weight moves only the critic's clipping; gymnax-blines' one optimizer uses 0.5.
    _float(
        "vf_coef",
        1.0,
        0.0,
        100.0,
        "value-loss coefficient (not swept; the paper's library 1.0; with "
        "optimizer=separate it moves only the critic's gradient clipping)",
        low_open=True,
    ),
    # --- outer-PPO: traced floats (baseline values: 1, 0, 0, 0; agents/outer.py) ---
    # sigma = 0 is admitted since outer-adam and outer-rmsprop fix it (no SGD step: their normalised
    # step replaces it); a method that searches sigma refuses 0 (studies.methods.outer_values).
    _float(
        "outer_lr",
        1.0,
        0.0,
        100.0,
        "outer learning rate sigma (baseline 1; 0: no SGD step, as outer-adam and "
        "outer-rmsprop fix it)",
    ),
    _float(
        "outer_momentum", 0.0, 0.0, 1.0, "outer Nesterov momentum mu (baseline 0)", high_open=True
    ),
    _float("bias_lr", 0.0, 0.0, 100.0, "biased-initialization step alpha (baseline 0)"),
    _float(
        "bias_momentum",
        0.0,
        0.0,
        1.0,
        "biased-initialization momentum (damped average)",
        high_open=True,
    ),
    # --- adaptive outer optimizers: traced floats, baseline values 0 for the rates (no
    # step; the decays are then unused, and take outer-adam's and outer-rmsprop's defaults). The eps
    # are fixed constants (agents.outer.ADAM_EPS, RMSPROP_EPS: 1e-8). The rates anneal as the inner
    # ones do.
    _float(
        "adam_lr",
        0.0,
        0.0,
        1.0,
        "outer-Adam learning rate, about the step per coordinate, annealed linearly to 0 "
        "(baseline 0: no Adam step)",
    ),
    _float(
        "adam_b1",
        0.9,
        0.0,
        1.0,
        "outer-Adam first-moment decay b1 (used only where adam_lr > 0)",
        high_open=True,
    ),
    _float(
        "adam_b2",
        0.99,
        0.0,
        1.0,
        "outer-Adam second-moment decay b2 (used only where adam_lr > 0; 0.99, not "
        "optax's 0.999: see studies.methods)",
        high_open=True,
    ),
    _float(
        "rmsprop_lr",
        0.0,
        0.0,
        1.0,
        "outer-RMSProp learning rate, about the step per coordinate, annealed "
        "linearly to 0 (baseline 0: no RMSProp step)",
    ),
    _float(
        "rmsprop_decay",
        0.9,
        0.0,
        1.0,
        "outer-RMSProp decay of the squared outer gradient (used only where rmsprop_lr > 0)",
        high_open=True,
    ),
    # Asadi et al. 2023 ("Resetting the optimizer in deep RL"): a whole number, traced (as float32) so
    # that configurations with different N share one program.
    HParamSpec(
        "outer_reset_every",
        "int",
        False,
        0,
        "reset the outer Nesterov, Adam and RMSProp states after every "
        "N-th outer step (0: never, the baseline)",
        0,
        1_000_000,
    ),
    # --- network (static) ---
    _int("num_layers", 2, 1, 16, "hidden layers of the actor and of the critic MLP (task default)"),
    _int(
        "hidden_size",
        256,
        1,
        8192,
        "units per hidden layer (task default; the activation: activation)",
    ),
    # --- environment options (static) ---
    HParamSpec(
        "backend",
        "choice",
        True,
        "spring",
        "Brax physics backend",
        choices=("spring", "generalized", "positional", "mjx"),
        suites=("brax",),
    ),
    # Default false, as the paper's library: Stoix's Jumanji wrapper carried ``action_mask`` in the
    # observation, but its ff_ppo actor (stoix/networks/base.py ``FeedForwardActor.__call__``) feeds
    # the head ``CategoricalHead`` (stoix/networks/heads.py), which takes no mask.
    HParamSpec(
        "action_masks",
        "bool",
        True,
        False,
        "apply Jumanji action masks to the policy (default false, as the paper's library)",
        suites=("jumanji",),
    ),
    # How game_2048's board reaches the MLP: this project's one-hot of each tile's exponent (4 x 4 x 18),
    # or the exponents themselves as 16 floats, as the paper's library fed them (Stoix's JumanjiWrapper
    # with ``observation_attribute: board``, then FlattenObservationWrapper). benchmarks/README.md, "Stoix".
    HParamSpec(
        "board_encoding",
        "choice",
        True,
        "one_hot",
        "game_2048's board as the MLP sees it: one_hot (each tile's exponent one-hot, 288 inputs) | "
        "exponents (the 16 exponents as floats, as the paper's library)",
        choices=("one_hot", "exponents"),
        suites=("jumanji",),
        tasks=("game_2048",),
    ),
    # Time limits as the paper's library (Stoix) handled them; see agents/envs/types.py for
    # the three modes and the Stoix code each default follows. Brax tasks override it with 'drop'.
    HParamSpec(
        "truncation",
        "choice",
        True,
        "terminate",
        "time-limit ends: terminate (no bootstrap; MinAtar, Jumanji default) | drop (zero advantage at the "
        "truncated step; Brax default) | bootstrap (GAE bootstraps V(next_obs))",
        choices=("terminate", "drop", "bootstrap"),
    ),
    # --- trainer options (static) ---
    # A tanh-squashed Gaussian policy (Brax) as the paper's library computes it or as this trainer did;
    # agents/distributions.py (TanhGaussianHead) says what each does; benchmarks/README.md, "Stoix".
    HParamSpec(
        "tanh_log_prob",
        "choice",
        True,
        "exact",
        "continuous actions' log-probability: exact (of the pre-tanh sample) | clipped (of the squashed "
        "action, clipped 1e-3 from the bounds with tail masses beyond, as the paper's library)",
        choices=("exact", "clipped"),
        suites=("brax",),
    ),
    HParamSpec(
        "tanh_entropy",
        "choice",
        True,
        "gaussian",
        "continuous actions' entropy bonus: gaussian (the pre-tanh Gaussian's) | sampled (plus the tanh "
        "Jacobian's log-determinant at one sample, as the paper's library)",
        choices=("gaussian", "sampled"),
        suites=("brax",),
    ),
    # Advantage standardisation: the paper's library (Stoix: ``standardize_advantages`` in
    # ``batch_truncated_generalized_advantage_estimation``) standardises once per rollout batch,
    # (A - mean) / sqrt(var + 1e-5) over all T x N advantages; this trainer first standardised each
    # minibatch, (A - mean) / (std + 1e-8), as PureJaxRL and rejax do. benchmarks/README.md, "Stoix".
    HParamSpec(
        "adv_norm",
        "choice",
        True,
        "batch",
        "advantage standardisation: batch (once per rollout, as the paper's library) | minibatch (per "
        "minibatch, as PureJaxRL; the legacy value older studies resume with) | off",
        choices=("batch", "minibatch", "off"),
    ),
    # Learning-rate annealing: the paper's library (``make_learning_rate_schedule``) and PureJaxRL lower the
    # rate once per iteration, lr * (1 - k / iterations) through iteration k's updates; this trainer first
    # lowered it at every minibatch update, lr * (1 - u / updates) (at most 1/iterations lower).
    HParamSpec(
        "lr_schedule",
        "choice",
        True,
        "iteration",
        "learning rates: iteration (linear annealing to 0 in steps of one iteration, as the paper's "
        "library) | update (in steps of one update; the legacy value) | constant (no "
        "annealing, as gymnax-blines and rejax)",
        choices=("iteration", "update", "constant"),
    ),
    # The network and the optimizer (gymnax-blines' PPO learns breakout where this trainer, at its
    # hyperparameters, plateaued; benchmarks/README.md, "Breakout against gymnax-blines").
    # agents/networks.py and agents/static.py say what each value does. Which activation the paper's
    # fork used is not known (its library had silu for one period, relu before and after); the
    # evidence decides: relu (benchmarks/README.md, "Breakout against gymnax-blines").
    HParamSpec(
        "activation",
        "choice",
        True,
        "relu",
        "hidden-layer nonlinearity of actor and critic: relu (default) | silu (the paper's library "
        "for a while; the legacy value older studies resume with) | tanh",
        choices=("relu", "silu", "tanh"),
    ),
    HParamSpec(
        "kernel_init",
        "choice",
        True,
        "orthogonal",
        "weights at init: orthogonal (gain sqrt 2 in the torso, 0.01 policy, 1.0 value; the paper's "
        "library) | lecun_normal (flax's default, as gymnax-blines)",
        choices=("orthogonal", "lecun_normal"),
    ),
    HParamSpec(
        "bias_init",
        "choice",
        True,
        "zeros",
        "biases at init: zeros (the paper's library) | uniform (in [0, 0.05), as gymnax-blines)",
        choices=("zeros", "uniform"),
    ),
    HParamSpec(
        "optimizer",
        "choice",
        True,
        "separate",
        "separate (an Adam per network, each clipping its own gradient; the paper's library) | joint "
        "(one optimizer: actor loss + vf_coef x value loss, clipped over both networks; gymnax-blines)",
        choices=("separate", "joint"),
    ),
)

BY_NAME: dict[str, HParamSpec] = {h.name: h for h in HPARAMS}

# Settings added after configurations were first recorded, with the value that reproduces how an
# agent recorded without them was trained (the trainer before the setting existed): a stored
# configuration that lacks one of them means this value (``with_legacy``).
LEGACY: dict[str, Any] = {
    "adv_norm": "minibatch",
    "lr_schedule": "update",
    "activation": "silu",
    "kernel_init": "orthogonal",
    "bias_init": "zeros",
    "optimizer": "separate",
    "vf_coef": 1.0,
}

# Outer hyperparameters added after configurations were first recorded (the adaptive outer
# optimizers and the reset): a stored configuration that lacks them was trained with the rule
# before them, i.e. with their baseline values (``with_legacy``). Kept apart from ``LEGACY``, whose
# names are the trainer options a baseline study records in its ``trainer`` attribute
# (``sweeper.stages.baseline``): a stored study's record must stay what it is for it to resume.
LEGACY_OUTER: dict[str, Any] = {
    "adam_lr": 0.0,
    "adam_b1": 0.9,
    "adam_b2": 0.99,
    "rmsprop_lr": 0.0,
    "rmsprop_decay": 0.9,
    "outer_reset_every": 0,
}

BASE_NAMES: tuple[str, ...] = (
    "num_envs",
    "rollout_length",
    "num_epochs",
    "num_minibatches",
    "actor_lr",
    "critic_lr",
    "gamma",
    "gae_lambda",
    "clip_eps",
    "max_grad_norm",
    "reward_scale",
)
TRUNCATION_MODES: tuple[str, ...] = ("terminate", "drop", "bootstrap")
OUTER_NAMES: tuple[str, ...] = (
    "outer_lr",
    "outer_momentum",
    "bias_lr",
    "bias_momentum",
    "adam_lr",
    "adam_b1",
    "adam_b2",
    "rmsprop_lr",
    "rmsprop_decay",
    "outer_reset_every",
)
TRACED_NAMES: tuple[str, ...] = tuple(h.name for h in HPARAMS if not h.static)
# The outer values of plain PPO (theta_{k+1} = theta*_k); a method moves only those it owns
# (studies.methods). The decays are inert at rate 0; their values are the adaptive methods' defaults.
BASELINE_OUTER: dict[str, float] = {
    "outer_lr": 1.0,
    "outer_momentum": 0.0,
    "bias_lr": 0.0,
    "bias_momentum": 0.0,
    **LEGACY_OUTER,
}


def spec(name: str) -> HParamSpec:
    """The spec for ``name``; raises KeyError with the allowed names."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown hyperparameter {name!r}; allowed: {', '.join(BY_NAME)}") from None


def with_legacy(values: dict[str, Any]) -> dict[str, Any]:
    """A stored configuration completed with ``LEGACY`` and ``LEGACY_OUTER`` values for the
    settings it predates."""
    return {**LEGACY, **LEGACY_OUTER, **values}


def applicable(suite: str, task: str | None = None) -> tuple[HParamSpec, ...]:
    """The hyperparameters that apply to a task of ``suite`` (to ``task``, where given)."""
    return tuple(
        h
        for h in HPARAMS
        if (h.suites is None or suite in h.suites)
        and (h.tasks is None or task is None or task in h.tasks)
    )
