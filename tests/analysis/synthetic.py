"""Synthetic results tables with known structure, in the database layer's schema.

Each task has a return range [lo, lo + span]; an agent's return is lo + span * quality (+ noise),
where quality depends on the method and its grid point (outer-LR peaks at sigma = 1.5,
outer-Nesterov diverges where sigma + mu is large, biased init degrades with alpha).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

METHODS = ("baseline", "outer-lr", "outer-nesterov", "biased-init")
BASE = {"num_envs": 64, "rollout_length": 32, "num_epochs": 4, "num_minibatches": 8, "actor_lr": 3e-4,
        "critic_lr": 3e-4, "gamma": 0.99, "gae_lambda": 0.95, "clip_eps": 0.2, "max_grad_norm": 0.5,
        "reward_scale": 1.0, "ent_coef": 0.001, "num_layers": 2, "hidden_size": 64}
OUTER_BASELINE = {"outer_lr": 1.0, "outer_momentum": 0.0, "bias_lr": 0.0, "bias_momentum": 0.0}


@dataclass
class Spec:
    suites: dict[str, tuple[str, ...]] = field(default_factory=lambda: {
        "brax": ("ant", "hopper"), "minatar": ("breakout", "freeway")})
    final_methods: tuple[str, ...] = METHODS
    grid_methods: tuple[str, ...] = METHODS[1:]
    baseline_trials: int = 12
    final_seeds: int = 8
    num_evals: int = 5
    sigmas: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 2.5)
    nesterov_sigmas: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    nesterov_mus: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    bias_alphas: tuple[float, ...] = (0.1, 0.4, 0.7, 1.0)
    bias_mus: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9)
    evaluations: bool = True
    seed: int = 0


def _quality(method: str, p: dict) -> float:
    if method == "baseline":
        return 0.5
    if method == "outer-lr":
        return 0.75 - 0.12 * (p["outer_lr"] - 1.5) ** 2
    if method == "outer-nesterov":
        if p["outer_lr"] + p["outer_momentum"] > 1.75:
            return np.nan  # diverges
        return 0.7 - 0.5 * abs(p["outer_lr"] * (1 + p["outer_momentum"]) - 1.2)
    return 0.65 - 0.3 * p["bias_lr"] + 0.02 * p["bias_momentum"]


def _grid(method: str, s: Spec) -> list[dict]:
    if method == "outer-lr":
        return [{"outer_lr": v} for v in s.sigmas]
    if method == "outer-nesterov":
        return [{"outer_lr": a, "outer_momentum": b} for a in s.nesterov_sigmas for b in s.nesterov_mus]
    return [{"bias_lr": a, "bias_momentum": b} for a in s.bias_alphas for b in s.bias_mus]


def make_dataset(spec: Spec | None = None) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(runs, evaluations, trials) for ``spec``."""
    s = spec or Spec()
    rng = np.random.default_rng(s.seed)
    runs, evals, trials = [], [], []
    run_id = 0

    def add(task, suite, method, phase, seed, params, quality, lo, span, study=None, trial=None, total=10_000_000):
        nonlocal run_id
        run_id += 1
        diverged = not np.isfinite(quality)
        ret = None if diverged else lo + span * float(np.clip(quality + rng.normal(0, 0.05), 0, 1))
        runs.append({"id": run_id, "study_name": study, "trial_number": trial, "task": task, "suite": suite,
                     "method": method, "phase": phase, "seed": seed,
                     "hyperparameters": {**BASE, **OUTER_BASELINE, **params}, "total_timesteps": total,
                     "final_return": ret, "status": "diverged" if diverged else "ok",
                     "wall_seconds": 1.0, "created_at": pd.Timestamp("2024-01-01")})
        return run_id, ret

    for suite, tasks in s.suites.items():
        for t_index, task in enumerate(tasks):
            lo, span = 10.0 * t_index - 5.0, 100.0 * (t_index + 1)
            batch = 64 * (32 + 16 * t_index)  # tasks differ in batch size, so in evaluation steps
            if "baseline" in s.final_methods or s.baseline_trials:
                for n in range(s.baseline_trials):
                    q = 0.2 + 0.3 * n / max(1, s.baseline_trials - 1) + rng.normal(0, 0.05)
                    rets = [add(task, suite, "baseline", "sweep", int(rng.integers(0, 10000)),
                                {"actor_lr": 1e-4 * (n + 1)}, q, lo, span, f"{task}/baseline", n)[1]
                            for _ in range(4)]
                    trials.append({"study_name": f"{task}/baseline", "task": task, "method": "baseline",
                                   "number": n, "value": float(np.mean(rets)), "state": "COMPLETE"})
                trials.append({"study_name": f"{task}/baseline", "task": task, "method": "baseline",
                               "number": s.baseline_trials, "value": None, "state": "FAIL"})
            for method in s.grid_methods:
                for point in _grid(method, s):
                    q = _quality(method, {**OUTER_BASELINE, **point})
                    for k in range(4):
                        add(task, suite, method, "sweep", 20000 + k, point, q, lo, span, f"{task}/{method}")
            for method in s.final_methods:
                point = {"outer-lr": {"outer_lr": 1.5}, "outer-nesterov": {"outer_lr": 0.6, "outer_momentum": 0.5},
                         "biased-init": {"bias_lr": 0.1, "bias_momentum": 0.9}}.get(method, {})
                q = _quality(method, {**OUTER_BASELINE, **point})
                for k in range(s.final_seeds):
                    rid, ret = add(task, suite, method, "final", 50000 + k, point, q, lo, span)
                    if s.evaluations:
                        for e in range(1, s.num_evals + 1):
                            step = e * (10_000_000 // batch // s.num_evals) * batch
                            value = None if ret is None else lo + (ret - lo) * e / s.num_evals
                            evals.append({"run_id": rid, "step": step, "mean_return": value})
    return pd.DataFrame(runs), pd.DataFrame(evals, columns=["run_id", "step", "mean_return"]), \
        pd.DataFrame(trials, columns=["study_name", "task", "method", "number", "value", "state"])


def final_run(task: str, suite: str, method: str, seed: int, final_return: float | None,
              phase: str = "final", status: str | None = None, run_id: int | None = None) -> dict:
    """One runs row, for hand-built tables."""
    return {"id": run_id if run_id is not None else hash((task, method, seed, phase)) % 10**9,
            "study_name": None, "trial_number": None, "task": task, "suite": suite, "method": method,
            "phase": phase, "seed": seed, "hyperparameters": {**BASE, **OUTER_BASELINE},
            "total_timesteps": 1000, "final_return": final_return,
            "status": status or ("ok" if final_return is not None else "diverged"),
            "wall_seconds": 1.0, "created_at": None}
