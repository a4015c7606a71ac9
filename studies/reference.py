"""The paper's published numbers, transcribed from the appendix tables of
"Beyond the Boundaries of Proximal Policy Optimization" (outer-PPO). Declarative data only.

* ``NORMALISATION_BOUNDS``: table "Minimum and maximum returns used for normalization".
* ``PAPER_BASE``: table "Optimal values from baseline sweep up to trial 500", the 11 base PPO
  hyperparameters per task: the frozen *base* of the outer grids, NOT the final baseline (best of
  all 600 trials, unpublished).
* ``PAPER_OUTER``: table "Optimal hyperparameters per task for each outer-PPO method".

Values are rounded as printed (two decimals, or two significant figures for learning rates), so
runs with them are close to, not identical with, the paper's. Paper row names map to our task
names (``studies.tasks``). Two published optima lie off the paper's grids and are degenerate
(``DEGENERATE``): maze outer-Nesterov (sigma 0.9, mu 0.0) and breakout biased init (alpha 0.0,
mu 0.5). Full notes: docs/decisions/studies.md, "studies/reference.py".
"""

from __future__ import annotations

from studies.hparams import BASE_NAMES, BASELINE_OUTER

PAPER_GAMMA_NOTE = (
    "paper values: base PPO row = best of the baseline sweep's first 500 trials (the outer "
    "methods' frozen base, not the unpublished final baseline), rounded as printed (e.g. gamma 1.00)"
)

METHODS: tuple[str, ...] = ("baseline", "outer-lr", "outer-nesterov", "biased-init")

# The 14 paper tasks, in the order of the tables (Brax, Jumanji, MinAtar).
PAPER_TASKS: tuple[str, ...] = (
    "ant",
    "halfcheetah",
    "hopper",
    "humanoid",
    "humanoidstandup",
    "walker2d",
    "game_2048",
    "snake",
    "rubiks_cube",
    "maze",
    "asterix",
    "breakout",
    "freeway",
    "space_invaders",
)

# Table "Minimum and maximum returns used for normalization": (min, max).
NORMALISATION_BOUNDS: dict[str, tuple[float, float]] = {
    "ant": (-2958.14, 13466.48),
    "halfcheetah": (-587.37, 7859.28),
    "hopper": (21.03, 3697.39),
    "humanoid": (207.63, 11851.71),
    "humanoidstandup": (6686.00, 71897.67),
    "walker2d": (-32.44, 2558.61),
    "game_2048": (989.50, 29084.63),
    "snake": (0.00, 92.55),
    "rubiks_cube": (0.00, 0.66),
    "maze": (0.03, 0.84),
    "asterix": (0.30, 64.46),
    "breakout": (0.00, 92.86),
    "freeway": (0.00, 66.13),
    "space_invaders": (0.00, 191.80),
}


def _base(
    num_envs: int,
    rollout_length: int,
    num_epochs: int,
    num_minibatches: int,
    actor_lr: float,
    critic_lr: float,
    gamma: float,
    gae_lambda: float,
    clip_eps: float,
    max_grad_norm: float,
    reward_scale: float,
) -> dict[str, float | int]:
    row = dict(
        num_envs=num_envs,
        rollout_length=rollout_length,
        num_epochs=num_epochs,
        num_minibatches=num_minibatches,
        actor_lr=actor_lr,
        critic_lr=critic_lr,
        gamma=gamma,
        gae_lambda=gae_lambda,
        clip_eps=clip_eps,
        max_grad_norm=max_grad_norm,
        reward_scale=reward_scale,
    )
    assert tuple(row) == BASE_NAMES
    return row


# Table "Optimal values from baseline sweep up to trial 500" (tab:sweep_results). Columns:
# Parallel env., Rollout, Num. epoch, Num. m-batch, Actor lr, Critic lr, Discount gamma,
# GAE lambda, Clip eps, Max g. norm, Reward scale.
PAPER_BASE: dict[str, dict[str, float | int]] = {
    # Brax
    "ant": _base(128, 8, 2, 32, 3.0e-4, 1.4e-4, 0.98, 0.70, 0.21, 4.85, 0.14),
    "halfcheetah": _base(64, 64, 3, 16, 3.9e-4, 4.4e-4, 0.99, 0.94, 0.13, 2.40, 0.46),
    "hopper": _base(64, 64, 2, 64, 6.3e-4, 3.6e-4, 1.00, 0.96, 0.17, 3.54, 3.95),
    "humanoid": _base(256, 64, 4, 64, 1.0e-4, 1.0e-4, 0.98, 0.89, 0.34, 3.30, 0.14),
    "humanoidstandup": _base(64, 64, 3, 32, 3.0e-4, 8.2e-4, 0.99, 0.98, 0.10, 4.65, 0.35),
    "walker2d": _base(256, 32, 4, 64, 5.4e-4, 8.2e-4, 1.00, 0.92, 0.12, 3.74, 22.54),
    # MinAtar
    "asterix": _base(128, 128, 3, 64, 8.3e-4, 2.1e-5, 1.00, 0.20, 0.30, 2.28, 6.62),
    "breakout": _base(64, 16, 14, 16, 1.8e-4, 1.2e-4, 0.90, 0.53, 0.16, 0.25, 5.19),
    "freeway": _base(64, 128, 10, 2, 6.9e-4, 1.3e-4, 0.98, 0.70, 0.15, 4.71, 6.64),
    "space_invaders": _base(128, 32, 16, 2, 3.0e-5, 1.1e-4, 0.98, 1.00, 0.25, 0.35, 0.61),
    # Jumanji
    "game_2048": _base(1024, 8, 9, 32, 4.9e-4, 3.8e-4, 0.99, 0.04, 0.28, 2.56, 0.13),
    "maze": _base(256, 32, 7, 64, 6.5e-4, 4.3e-4, 0.98, 0.66, 0.14, 2.46, 1.97),
    "rubiks_cube": _base(64, 256, 13, 4, 9.0e-4, 2.2e-4, 0.99, 0.55, 0.14, 3.45, 11.03),
    "snake": _base(1024, 8, 11, 4, 6.0e-4, 6.0e-4, 1.00, 0.46, 0.12, 2.52, 20.48),
}


def _outer(
    sigma: float, nest_sigma: float, nest_mu: float, alpha: float, bias_mu: float
) -> dict[str, dict[str, float]]:
    return {
        "outer-lr": {"outer_lr": sigma},
        "outer-nesterov": {"outer_lr": nest_sigma, "outer_momentum": nest_mu},
        "biased-init": {"bias_lr": alpha, "bias_momentum": bias_mu},
    }


# Table "Optimal hyperparameters per task for each outer-PPO method". Columns:
# Outer-LR sigma | Outer-Nesterov sigma, mu | Biased Initialization alpha, mu.
PAPER_OUTER: dict[str, dict[str, dict[str, float]]] = {
    # Brax
    "ant": _outer(0.5, 0.7, 0.2, 0.1, 0.8),
    "halfcheetah": _outer(0.5, 0.4, 0.5, 0.2, 0.8),
    "hopper": _outer(1.5, 0.9, 0.4, 0.5, 0.8),
    "humanoid": _outer(1.9, 0.5, 0.7, 0.1, 0.4),
    "humanoidstandup": _outer(2.1, 0.5, 0.3, 0.5, 0.8),
    "walker2d": _outer(2.0, 0.9, 0.6, 0.4, 0.0),
    # Jumanji
    "game_2048": _outer(1.3, 0.8, 0.4, 0.3, 0.9),
    "snake": _outer(2.3, 1.0, 0.4, 0.7, 0.5),
    "rubiks_cube": _outer(1.7, 0.5, 0.7, 0.4, 0.3),
    "maze": _outer(0.9, 0.9, 0.0, 0.1, 0.5),
    # MinAtar
    "asterix": _outer(1.1, 0.6, 0.5, 0.1, 0.4),
    "breakout": _outer(1.1, 0.9, 0.1, 0.0, 0.5),
    "freeway": _outer(1.6, 0.9, 0.3, 0.2, 0.5),
    "space_invaders": _outer(1.3, 0.8, 0.2, 0.1, 0.9),
}

# Published optima that lie off the paper's stated grids (Nesterov mu in [0.1, 0.9], bias alpha
# in [0.1, 1.0]) and reduce to a simpler method.
DEGENERATE: dict[tuple[str, str], str] = {
    ("maze", "outer-nesterov"): (
        "published outer-Nesterov optimum (sigma 0.9, mu 0.0) lies off the stated mu grid "
        "[0.1, 0.9]; with zero momentum it is exactly outer-LR with sigma 0.9."
    ),
    ("breakout", "biased-init"): (
        "published biased-initialization optimum (alpha 0.0, mu 0.5) lies off the stated alpha "
        "grid [0.1, 1.0]; with zero bias step it is exactly plain PPO (the baseline)."
    ),
}


def _check_task(task: str) -> None:
    if task not in PAPER_BASE:
        allowed = ", ".join(PAPER_TASKS)
        if task == "cartpole":
            raise KeyError(
                f"task 'cartpole' has no paper values (sanity task outside the "
                f"paper); paper tasks: {allowed}"
            )
        raise KeyError(f"no paper values for task {task!r}; paper tasks: {allowed}")


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise KeyError(f"unknown method {method!r}; allowed: {', '.join(METHODS)}")


def paper_hparams(task: str, method: str) -> dict[str, float | int]:
    """The paper's configuration for ``task`` under ``method``: the 11 base values (trial-500
    freeze, rounded as printed) plus every outer value, those the method does not set taking
    their baseline values (outer_lr 1, outer_momentum 0, bias_lr 0, bias_momentum 0, and no
    adaptive step or reset: ``studies.hparams.BASELINE_OUTER``).

    Raises KeyError naming the allowed tasks or methods. A fresh dict is returned each call.
    """
    _check_method(method)
    _check_task(task)
    out: dict[str, float | int] = dict(PAPER_BASE[task])
    out.update(BASELINE_OUTER)
    if method != "baseline":
        out.update(PAPER_OUTER[task][method])
    return out


def degenerate_note(task: str, method: str) -> str | None:
    """The note if the paper's optimum for (task, method) is a degenerate off-grid one, else None.

    Raises KeyError for an unknown method; any task name is accepted (non-paper tasks give None).
    """
    _check_method(method)
    return DEGENERATE.get((task, method))
