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
BASE = {
    "num_envs": 64,
    "rollout_length": 32,
    "num_epochs": 4,
    "num_minibatches": 8,
    "actor_lr": 3e-4,
    "critic_lr": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_eps": 0.2,
    "max_grad_norm": 0.5,
    "reward_scale": 1.0,
    "ent_coef": 0.001,
    "num_layers": 2,
    "hidden_size": 64,
}
OUTER_BASELINE = {"outer_lr": 1.0, "outer_momentum": 0.0, "bias_lr": 0.0, "bias_momentum": 0.0}


@dataclass
class Spec:
    suites: dict[str, tuple[str, ...]] = field(
        default_factory=lambda: {"brax": ("ant", "hopper"), "minatar": ("breakout", "freeway")}
    )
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
    trial_params: bool = True  # the trials carry Optuna parameters (actor_lr drives their values)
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
        return [
            {"outer_lr": a, "outer_momentum": b} for a in s.nesterov_sigmas for b in s.nesterov_mus
        ]
    return [{"bias_lr": a, "bias_momentum": b} for a in s.bias_alphas for b in s.bias_mus]


def make_dataset(spec: Spec | None = None) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(runs, evaluations, trials) for ``spec``."""
    s = spec or Spec()
    rng = np.random.default_rng(s.seed)
    param_rng = np.random.default_rng(s.seed + 1)  # its own stream: the other draws do not move
    runs, evals, trials = [], [], []
    run_id = 0

    def add(
        task,
        suite,
        method,
        phase,
        seed,
        params,
        quality,
        lo,
        span,
        study=None,
        trial=None,
        total=10_000_000,
    ):
        nonlocal run_id
        run_id += 1
        diverged = not np.isfinite(quality)
        ret = None if diverged else lo + span * float(np.clip(quality + rng.normal(0, 0.05), 0, 1))
        runs.append(
            {
                "id": run_id,
                "study_name": study,
                "trial_number": trial,
                "task": task,
                "suite": suite,
                "method": method,
                "phase": phase,
                "seed": seed,
                "hyperparameters": {**BASE, **OUTER_BASELINE, **params},
                "total_timesteps": total,
                "final_return": ret,
                "status": "diverged" if diverged else "ok",
                "wall_seconds": 1.0,
                "created_at": pd.Timestamp("2024-01-01"),
            }
        )
        return run_id, ret

    for suite, tasks in s.suites.items():
        for t_index, task in enumerate(tasks):
            lo, span = 10.0 * t_index - 5.0, 100.0 * (t_index + 1)
            batch = 64 * (32 + 16 * t_index)  # tasks differ in batch size, so in evaluation steps
            if "baseline" in s.final_methods or s.baseline_trials:
                for n in range(s.baseline_trials):
                    q = 0.2 + 0.3 * n / max(1, s.baseline_trials - 1) + rng.normal(0, 0.05)
                    rets = [
                        add(
                            task,
                            suite,
                            "baseline",
                            "sweep",
                            int(rng.integers(0, 10000)),
                            {"actor_lr": 1e-4 * (n + 1)},
                            q,
                            lo,
                            span,
                            f"{task}/baseline",
                            n,
                        )[1]
                        for _ in range(4)
                    ]
                    params = (
                        {
                            "actor_lr": 1e-5 * 100 ** (n / max(1, s.baseline_trials - 1)),
                            "gamma": float(param_rng.uniform(0.9, 1.0)),
                            "log2_num_envs": int(param_rng.integers(6, 11)),
                        }
                        if s.trial_params
                        else {}
                    )
                    trials.append(
                        {
                            "study_name": f"{task}/baseline",
                            "task": task,
                            "method": "baseline",
                            "number": n,
                            "value": float(np.mean(rets)),
                            "state": "COMPLETE",
                            "params": params,
                        }
                    )
                trials.append(
                    {
                        "study_name": f"{task}/baseline",
                        "task": task,
                        "method": "baseline",
                        "number": s.baseline_trials,
                        "value": None,
                        "state": "FAIL",
                        "params": {},
                    }
                )
            for method in s.grid_methods:
                for point in _grid(method, s):
                    q = _quality(method, {**OUTER_BASELINE, **point})
                    for k in range(4):
                        add(
                            task,
                            suite,
                            method,
                            "sweep",
                            20000 + k,
                            point,
                            q,
                            lo,
                            span,
                            f"{task}/{method}",
                        )
            for method in s.final_methods:
                point = {
                    "outer-lr": {"outer_lr": 1.5},
                    "outer-nesterov": {"outer_lr": 0.6, "outer_momentum": 0.5},
                    "biased-init": {"bias_lr": 0.1, "bias_momentum": 0.9},
                }.get(method, {})
                q = _quality(method, {**OUTER_BASELINE, **point})
                for k in range(s.final_seeds):
                    rid, ret = add(task, suite, method, "final", 50000 + k, point, q, lo, span)
                    if s.evaluations:
                        for e in range(1, s.num_evals + 1):
                            step = e * (10_000_000 // batch // s.num_evals) * batch
                            value = None if ret is None else lo + (ret - lo) * e / s.num_evals
                            evals.append({"run_id": rid, "step": step, "mean_return": value})
    return (
        pd.DataFrame(runs),
        pd.DataFrame(evals, columns=["run_id", "step", "mean_return"]),
        pd.DataFrame(
            trials, columns=["study_name", "task", "method", "number", "value", "state", "params"]
        ),
    )


def baseline_trials(
    task: str,
    n: int,
    driver: str | None,
    seed: int = 0,
    failed: tuple[int, ...] = (),
    freeze_at: int | None = None,
) -> pd.DataFrame:
    """A trials frame of one baseline study: ``n`` trials drawn uniformly over the whole search
    space (Optuna names: ``log2_num_envs``, ...); the value depends on the parameter ``driver``
    alone (None: pure noise), a steep function of its position in its range, plus small noise.
    Trial numbers in ``failed`` FAIL (no value)."""
    from studies.search_space import BASELINE_SPACE

    rng = np.random.default_rng(seed)
    rows = []
    for number in range(n):
        params, position = {}, 0.0
        for d in BASELINE_SPACE:
            name = f"log2_{d.name}" if d.scale == "pow2" else d.name
            if d.scale in ("pow2", "int"):
                value = int(rng.integers(int(d.low), int(d.high) + 1))
                unit = (value - d.low) / (d.high - d.low)
            elif d.scale == "log":
                unit = float(rng.uniform())
                value = float(d.low * (d.high / d.low) ** unit)
            else:
                unit = float(rng.uniform())
                value = float(d.low + unit * (d.high - d.low))
            params[name] = value
            if name == driver:
                position = unit
        value = 100.0 * position**2 + float(rng.normal(0, 0.5))
        state = "FAIL" if number in failed else "COMPLETE"
        rows.append(
            {
                "study_name": f"{task}/baseline",
                "task": task,
                "method": "baseline",
                "number": number,
                "value": None if state == "FAIL" else value,
                "state": state,
                "params": params,
                "freeze_at": freeze_at,
            }
        )
    return pd.DataFrame(rows)


def final_run(
    task: str,
    suite: str,
    method: str,
    seed: int,
    final_return: float | None,
    phase: str = "final",
    status: str | None = None,
    run_id: int | None = None,
) -> dict:
    """One runs row, for hand-built tables."""
    return {
        "id": run_id if run_id is not None else hash((task, method, seed, phase)) % 10**9,
        "study_name": None,
        "trial_number": None,
        "task": task,
        "suite": suite,
        "method": method,
        "phase": phase,
        "seed": seed,
        "hyperparameters": {**BASE, **OUTER_BASELINE},
        "total_timesteps": 1000,
        "final_return": final_return,
        "status": status or ("ok" if final_return is not None else "diverged"),
        "wall_seconds": 1.0,
        "created_at": None,
    }


def as_stored(
    runs: pd.DataFrame, seed: int = 0, batch: int = 16, preset: str = "paper"
) -> pd.DataFrame:
    """``runs`` as the sweep commands store them: the budget in the hyperparameters (``preset``'s),
    and wall and creation times as batches give them: per task, method and phase, consecutive
    groups of ``batch`` agents share one ``created_at`` and one ``wall_seconds``."""
    from studies.presets import PRESETS

    p = PRESETS[preset]
    budget = {
        "total_timesteps": p.total_timesteps,
        "num_evals": p.num_evals,
        "eval_episodes": p.eval_episodes,
        "final_eval_episodes": p.final_eval_episodes,
        "preset": p.name,
    }
    rng = np.random.default_rng(seed)
    out = runs.copy()
    clock = pd.Timestamp("2024-01-01", tz="UTC")
    wall, created = [0.0] * len(out), [clock] * len(out)
    for _, group in out.groupby(["task", "method", "phase"], sort=True):
        for start in range(0, len(group), batch):
            seconds = float(rng.uniform(60, 300))
            clock += pd.Timedelta(seconds=seconds)
            for pos in group.index[start : start + batch]:
                wall[out.index.get_loc(pos)], created[out.index.get_loc(pos)] = seconds, clock
    return out.assign(
        wall_seconds=wall,
        created_at=created,
        hyperparameters=[{**hp, **budget} for hp in out["hyperparameters"]],
    )


def provenance(
    runs: pd.DataFrame, trials: pd.DataFrame, spec: Spec | None = None, host: str = "node-01"
):
    """A ``Provenance`` as ``sweeper report`` gathers it for a storage that ``make_dataset(spec)``'s
    tables came from: each study's user_attrs as the sweep commands record them (baseline, grids,
    finals), every leased unit done by ``host``, and fixed software versions."""
    from analysis.card import HOST_COLUMNS, Provenance
    from studies.search_space import space_signature

    s = spec or Spec()
    studies, hosts = {}, []
    sampler = {
        "name": "TPESampler",
        "seed": s.seed,
        "seeding": "per-trial",
        "n_startup_trials": 10,
        "n_ei_candidates": 24,
        "multivariate": False,
        "constant_liar": True,
    }
    axes = {
        "outer-lr": [["outer_lr", list(s.sigmas)]],
        "outer-nesterov": [
            ["outer_lr", list(s.nesterov_sigmas)],
            ["outer_momentum", list(s.nesterov_mus)],
        ],
        "biased-init": [["bias_lr", list(s.bias_alphas)], ["bias_momentum", list(s.bias_mus)]],
    }
    for task in sorted(runs["task"].unique()):
        tr = trials[(trials["task"] == task) & (trials["state"] == "COMPLETE")]
        best = int(tr.loc[tr["value"].idxmax(), "number"]) if len(tr) else 0
        finals = runs[(runs["task"] == task) & (runs["phase"] == "final")]
        attrs = {
            "task": task,
            "preset": "paper",
            "sets": [],
            "method": "baseline",
            "search_space": space_signature(),
            "optuna_version": "4.9.0",
            "seed": s.seed,
            "sampler": sampler,
            "target": s.baseline_trials,
            "uuid": f"{task}-baseline",
            "frozen_base": {str(s.baseline_trials): best},
        }
        if "baseline" in set(finals["method"]):
            attrs["final_config"] = {
                "hyperparameters": {**BASE, **OUTER_BASELINE},
                "source": f"best of the first {len(tr)} completed baseline trials: trial {best}",
            }
        studies[f"{task}/baseline"] = attrs
        hosts.append((f"{task}/baseline", "trial", host, len(tr)))
        for method in s.grid_methods:
            points = _grid(method, s)
            grid = {
                "task": task,
                "method": method,
                "preset": "paper",
                "freeze_at": s.baseline_trials,
                "base_trial": best,
                "base": dict(BASE),
                "grid": axes[method],
                "grid_stride": 1,
                "with_zero": False,
                "sets": [],
                "seed": s.seed,
                "target": len(points),
                "uuid": f"{task}-{method}",
            }
            used = finals.loc[finals["method"] == method, "hyperparameters"]
            if len(used):
                grid["final_config"] = {
                    "hyperparameters": dict(used.iloc[0]),
                    "source": f"best of {len(points)}/{len(points)} grid points",
                }
            studies[f"{task}/{method}"] = grid
            hosts.append((f"{task}/{method}", "grid", host, len(points)))
        for method in sorted(set(finals["method"])):
            hosts.append(
                (f"{task}/{method}", "final", host, int((finals["method"] == method).sum()))
            )
    versions = {
        "python": "3.11.2",
        "jax": "0.10.2",
        "jaxlib": "0.10.2",
        "brax": "0.14.2",
        "jumanji": "1.1.2",
        "gymnax": "1.0.1",
        "optuna": "4.9.0",
    }
    return Provenance(
        studies=studies, hosts=pd.DataFrame(hosts, columns=list(HOST_COLUMNS)), versions=versions
    )
