"""The report's reproducibility card, after the reporting checklist of Eimer, Lindauer & Raileanu
(2023), "Hyperparameters in Reinforcement Learning and How To Tune Them" (ICML): the search space,
the HPO method and its arguments, the budgets, the tuning and the test seeds (disjoint), the
selected configurations, the hardware, the software and the run time.

``reproducibility_card`` is a pure function of the ``runs`` and ``trials`` frames and a
``Provenance`` (the studies' recorded ``user_attrs``, the hosts of the leased work, the software
versions installed here, labelled as such). What the storage does not record is said to be "not
recorded", never filled in from this code's defaults.

Output frames, with columns ``item, scope, value, source``: ``overview`` (one row per item over
every task, scope 'all') and ``per_task`` (per task, or 'task / method'); and ``wall``: ``task,
phase, agents, agent_seconds, batches, batch_seconds``.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from analysis import safe_text
from analysis.frames import coerce_runs, coerce_trials
from analysis.names import (
    ALL_OUTER,
    COOPT_METHODS,
    GRID_AXES,
    PARAM_SYMBOLS,
    ordered_methods,
    ordered_suites,
)
from studies import paper_finals as PF
from studies.coopt import rule_of
from studies.formatting import duration
from studies.search_space import BASELINE_SPACE, Grid, space_signature
from studies.versions import versions

NOT_RECORDED = "not recorded"
CARD_COLUMNS: tuple[str, ...] = ("item", "scope", "value", "source")
WALL_COLUMNS: tuple[str, ...] = (
    "task",
    "phase",
    "agents",
    "agent_seconds",
    "batches",
    "batch_seconds",
)
HOST_COLUMNS: tuple[str, ...] = ("study_name", "kind", "host", "units")
VERSION_PACKAGES: tuple[str, ...] = (
    "python",
    "jax",
    "jaxlib",
    "brax",
    "jumanji",
    "gymnax",
    "optuna",
)
ITEMS: tuple[str, ...] = (
    "tasks",
    "study file",
    "HPO method",
    "search space",
    "budget per agent",
    "trials and agents",
    "tuning seeds",
    "test seeds",
    "frozen base",
    "final configuration",
    "hosts",
    "device",
    "software",
    "wall time",
)
CITATION = (
    'Eimer, Lindauer & Raileanu (2023), "Hyperparameters in Reinforcement Learning and How To Tune '
    'Them", ICML'
)
_UNIT_WORDS = {
    "trial": ("trial", "trials"),
    "grid": ("grid point", "grid points"),
    "final": ("final seed", "final seeds"),
}


@dataclass(frozen=True)
class Provenance:
    """What the storage records besides the runs and the trials, and the report machine's versions.

    studies: study name ('{task}/{method}') -> its Optuna ``user_attrs`` as stored.
    hosts: the finished leased work per study, kind ('trial' | 'grid' | 'final') and host of the
      worker that did it (columns HOST_COLUMNS; host None where no recorded worker did it, e.g.
      imported work); None: the storage has no such record at all.
    versions: package -> version installed where the report is made ('python' included); None
      for a package that is not installed.
    """

    studies: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    hosts: pd.DataFrame | None = None
    versions: Mapping[str, str | None] = field(default_factory=dict)


@dataclass(frozen=True)
class Card:
    overview: pd.DataFrame
    per_task: pd.DataFrame
    wall: pd.DataFrame


def installed_versions(packages: Iterable[str] = VERSION_PACKAGES) -> dict[str, str | None]:
    """The installed version of each package (distribution metadata: nothing is imported)."""
    return versions(packages)


# ----------------------------------------------------------------------------- formatting


def _g(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, numbers.Integral):
        return f"{int(value):,}" if abs(int(value)) >= 10_000 else str(int(value))
    if isinstance(value, float):
        return f"{value:,.0f}" if value.is_integer() and abs(value) >= 10_000 else f"{value:g}"
    return str(value)


def _count(n: int, one: str, many: str | None = None) -> str:
    return f"{n:,} {one if n == 1 else (many or one + 's')}"


def _dimension(d: Any) -> str:
    """One recorded dimension ({name, scale, low, high}); shown as stored if it is not one."""
    try:
        name, scale, lo, hi = d["name"], d["scale"], d["low"], d["high"]
        if scale == "pow2":
            return f"{name} 2^{_g(int(lo))}..2^{_g(int(hi))}"
        if scale == "int":
            return f"{name} {_g(int(lo))}..{_g(int(hi))}"
        return f"{name} [{_g(float(lo))}, {_g(float(hi))}]" + (" log" if scale == "log" else "")
    except (TypeError, KeyError, ValueError):
        return str(d)


def _sets(sets: Any) -> str:
    pairs = [p for p in sets or [] if isinstance(p, (list, tuple)) and len(p) == 2]
    return ", ".join(f"{k}={_g(v)}" for k, v in pairs)


def _values(hp: Mapping[str, Any], method: str) -> str:
    names = GRID_AXES.get(method) or GRID_AXES.get(
        rule_of(method), ()
    )  # a co-optimised variant: its method's axes
    return ", ".join(f"{PARAM_SYMBOLS.get(n, n)}={_g(hp[n])}" for n in names if n in hp)


def _row(item: str, scope: str, value: str, source: str) -> dict[str, str]:
    return {"item": item, "scope": scope, "value": value, "source": source}


# ----------------------------------------------------------------------------- the card


def reproducibility_card(
    runs: pd.DataFrame | None, trials: pd.DataFrame | None, provenance: Provenance | None = None
) -> Card:
    """The card of everything the storage holds (see the module docstring)."""
    prov = provenance or Provenance()
    rn = coerce_runs(runs)
    rn = rn[~rn["failed"]]
    tr = coerce_trials(trials)
    studies = {str(k): dict(v or {}) for k, v in prov.studies.items()}
    tasks = sorted(
        {t for t in rn["task"].dropna()}
        | {t for t in tr["task"].dropna()}
        | {name.partition("/")[0] for name in studies}
    )
    hosts = _hosts_frame(prov.hosts)
    per_task: list[dict[str, str]] = []
    for task in tasks:
        per_task.extend(
            _task_rows(task, rn[rn["task"] == task], tr[tr["task"] == task], studies, hosts)
        )
    wall = wall_table(rn)
    per_task.extend(_wall_rows(wall))
    per = pd.DataFrame(per_task, columns=list(CARD_COLUMNS))
    if len(per):  # by task, then in checklist order
        order = {k: i for i, k in enumerate(ITEMS)}
        per = per.assign(
            _t=per["scope"].map(lambda s: str(s).partition(" / ")[0]), _o=per["item"].map(order)
        )
        per = (
            per.sort_values(["_t", "_o"], kind="stable")
            .drop(columns=["_t", "_o"])
            .reset_index(drop=True)
        )
    overview = _overview(tasks, rn, per, studies, hosts, wall, prov.versions)
    return Card(overview=overview, per_task=per, wall=wall)


def _hosts_frame(hosts: pd.DataFrame | None) -> pd.DataFrame | None:
    if hosts is None:
        return None
    df = hosts.copy()
    for c in HOST_COLUMNS:
        if c not in df.columns:
            df[c] = None
    df["task"] = df["study_name"].map(lambda s: str(s).partition("/")[0])
    df["units"] = pd.to_numeric(df["units"], errors="coerce").fillna(0).astype(int)
    return df


def _task_rows(
    task: str,
    runs: pd.DataFrame,
    trials: pd.DataFrame,
    studies: dict[str, dict],
    hosts: pd.DataFrame | None,
) -> list[dict[str, str]]:
    base = studies.get(f"{task}/baseline")
    grids = {m: studies[f"{task}/{m}"] for m in ALL_OUTER if f"{task}/{m}" in studies}
    rows = [
        *_study_file_rows(task, studies),
        *_sampler_rows(task, base, grids),
        *_space_rows(task, base, grids),
        *_coopt_rows(task, studies),
        _budget_row(task, runs, base),
        _counts_row(task, runs, trials, studies),
        *_seed_rows(task, runs, base),
        _frozen_row(task, base, grids),
        *_final_rows(task, runs, studies),
        _hosts_row(task, hosts),
    ]
    return rows


def _study_file_rows(task: str, studies: dict[str, dict]) -> list[dict[str, str]]:
    """Per study of ``task`` started with ``--config``: the latest file it recorded, its path,
    digest and keys (the text stays in the storage: ``sweeper status --json``), and how many
    earlier files a resume replaced. None for a study without one."""
    rows = []
    for name in sorted(n for n in studies if n.partition("/")[0] == task):
        files = [f for f in studies[name].get("study_files") or [] if isinstance(f, Mapping)]
        if not files:
            continue
        last = files[-1]
        stored = last.get("keys")
        keys = stored if isinstance(stored, list) else []
        text = (
            f"{last.get('path', '?')} (sha256 {str(last.get('sha256', '?'))[:12]}; keys: "
            f"{', '.join(map(str, keys)) or 'none'})"
        )
        if len(files) > 1:
            text += f"; resumed with it after {_count(len(files) - 1, 'other file')}"
        scope = f"{task} / {name.partition('/')[2]}"
        rows.append(_row("study file", scope, str(safe_text.cell(text)), "study_files"))
    return rows


def _sampler_text(sampler: dict) -> str:
    args = ", ".join(
        f"{k}={v if isinstance(v, bool) else _g(v)}"
        for k, v in sampler.items()
        if k not in ("name", "seed", "seeding")
    )
    seeding = (
        ", reseeded per trial from (seed, trial number)"
        if sampler.get("seeding") == "per-trial"
        else ""
    )
    return (
        f"{sampler.get('name', '?')}({args}), seed {_g(sampler.get('seed', NOT_RECORDED))}{seeding}"
    )


def _coopt_rows(task: str, studies: dict[str, dict]) -> list[dict[str, str]]:
    """The sampler and search space of each co-optimisation study of ``task`` (``sweeper coopt``)."""
    rows = []
    for method in COOPT_METHODS:
        name = f"{task}/{method}"
        if name not in studies:
            continue
        attrs = studies[name]
        sampler, space = attrs.get("sampler"), attrs.get("search_space")
        rows.append(
            _row(
                "HPO method",
                f"{task} / {method}",
                _sampler_text(sampler) if isinstance(sampler, dict) else NOT_RECORDED,
                f"{name} user_attrs.sampler",
            )
        )
        if isinstance(space, list) and space:
            value = (
                f"{_count(len(space), 'dimension')} (base and outer hyperparameters together): "
                + "; ".join(_dimension(d) for d in space)
            )
            fixed = _sets(attrs.get("sets"))
            rows.append(
                _row(
                    "search space",
                    f"{task} / {method}",
                    value + (f". Fixed: {fixed}" if fixed else ""),
                    f"{name} user_attrs.search_space, sets",
                )
            )
        else:
            rows.append(
                _row("search space", f"{task} / {method}", NOT_RECORDED, f"{name} user_attrs")
            )
    return rows


def _sampler_rows(task: str, base: dict | None, grids: dict[str, dict]) -> list[dict[str, str]]:
    rows = []
    sampler = (base or {}).get("sampler")
    if isinstance(sampler, dict):
        rows.append(
            _row(
                "HPO method",
                f"{task} / baseline",
                _sampler_text(sampler),
                f"{task}/baseline user_attrs.sampler",
            )
        )
    else:
        rows.append(
            _row(
                "HPO method",
                f"{task} / baseline",
                NOT_RECORDED,
                "no baseline study" if base is None else f"{task}/baseline user_attrs",
            )
        )
    if grids:
        seeds = sorted({_g(g["seed"]) if "seed" in g else NOT_RECORDED for g in grids.values()})
        rows.append(
            _row(
                "HPO method",
                f"{task} / grids",
                f"exhaustive grid search, every point trained once "
                f"({', '.join(grids)}); agent seeds from seed {', '.join(seeds)}",
                "grid studies' user_attrs.seed",
            )
        )
    return rows


def _space_rows(task: str, base: dict | None, grids: dict[str, dict]) -> list[dict[str, str]]:
    rows = []
    space = (base or {}).get("search_space")
    if isinstance(space, list) and space:
        fixed = _sets((base or {}).get("sets"))
        full = space_signature(BASELINE_SPACE)
        if space == full:
            origin = "the paper's space, as studies/search_space.py has it"
        elif all(d in full for d in space):
            origin = f"the paper's space less {_count(len(full) - len(space), 'dimension')} fixed by --set"
        else:
            origin = "differs from studies/search_space.py"
        value = f"{_count(len(space), 'dimension')} ({origin}): " + "; ".join(
            _dimension(d) for d in space
        )
        if fixed:
            value += f". Fixed: {fixed}"
        rows.append(
            _row(
                "search space",
                f"{task} / baseline",
                value,
                f"{task}/baseline user_attrs.search_space, sets",
            )
        )
    else:
        rows.append(
            _row(
                "search space",
                f"{task} / baseline",
                NOT_RECORDED,
                "no baseline study" if base is None else f"{task}/baseline user_attrs",
            )
        )
    for method, attrs in grids.items():
        try:  # the grid as recorded (a shared file may hold anything: shown as stored if unreadable)
            grid = Grid(
                method,
                tuple(
                    (str(name), tuple(float(v) for v in values)) for name, values in attrs["grid"]
                ),
            )
            stride = max(1, int(attrs.get("grid_stride") or 1))
            zero = bool(attrs.get("with_zero"))
            described = []
            for name, _ in grid.axes:
                vals = grid.values(name, zero)[::stride]
                described.append(
                    f"{PARAM_SYMBOLS.get(name, name)} ({name}) {_g(min(vals))}..{_g(max(vals))}, "
                    f"{_count(len(vals), 'value')}"
                )
            points = int(attrs.get("target") or len(grid.points(stride, zero)))
        except (TypeError, KeyError, ValueError):
            value = (
                NOT_RECORDED
                if "grid" not in attrs
                else f"unreadable record: {str(attrs['grid'])[:200]}"
            )
            rows.append(
                _row(
                    "search space", f"{task} / {method}", value, f"{task}/{method} user_attrs.grid"
                )
            )
            continue
        if not grid.axes:
            rows.append(
                _row(
                    "search space",
                    f"{task} / {method}",
                    NOT_RECORDED,
                    f"{task}/{method} user_attrs.grid",
                )
            )
            continue
        value = (
            f"{_count(points, 'point')}: "
            + " × ".join(described)
            + (f" (every {stride}th value of the paper's grid)" if stride > 1 else "")
            + ("; 0.0 added (--with-zero)" if zero else "")
        )
        rows.append(
            _row(
                "search space",
                f"{task} / {method}",
                value,
                f"{task}/{method} user_attrs.grid, grid_stride, with_zero, target",
            )
        )
    return rows


def _budget_row(task: str, runs: pd.DataFrame, base: dict | None) -> dict[str, str]:
    agents = runs[runs["phase"].isin(["sweep", "final"])]
    found = []
    for hp, used in zip(agents["hyperparameters"], agents["total_timesteps"]):
        key = (
            hp.get("preset"),
            hp.get("total_timesteps"),
            hp.get("num_evals"),
            hp.get("eval_episodes"),
            hp.get("final_eval_episodes"),
            None if pd.isna(used) else int(used),
        )
        if key not in found:
            found.append(key)
    if not found:
        preset = (base or {}).get("preset")
        value = f"preset {preset} (no runs yet)" if preset else NOT_RECORDED
        return _row("budget per agent", task, value, f"{task}/baseline user_attrs.preset")
    texts = []
    for preset, steps, evals, episodes, final, used in found:
        if steps is None:
            steps_text = f"{_g(used)} steps used" if used is not None else f"steps {NOT_RECORDED}"
        else:
            steps_text = f"{_g(steps)} steps" + (
                f" ({_g(used)} used)" if used is not None and int(steps) != used else ""
            )
        preset = preset or (
            f"{(base or {})['preset']} (recorded by the study)"
            if (base or {}).get("preset")
            else NOT_RECORDED
        )
        text = (
            f"preset {preset}: {steps_text}, "
            + (
                f"{_g(evals)} evaluations × {_g(episodes)} episodes"
                if evals is not None
                else f"evaluations {NOT_RECORDED}"
            )
            + (f", final evaluation {_g(final)} episodes" if final is not None else "")
        )
        if text not in texts:
            texts.append(text)
    return _row(
        "budget per agent",
        task,
        "; ".join(texts[:4]) + (f"; and {len(texts) - 4} more" if len(texts) > 4 else ""),
        "runs.hyperparameters, runs.total_timesteps",
    )


def _counts_row(
    task: str, runs: pd.DataFrame, trials: pd.DataFrame, studies: dict[str, dict]
) -> dict[str, str]:
    parts = []
    sweep = runs[runs["phase"] == "sweep"]
    for method in ordered_methods(set(sweep["method"].dropna()) | set(trials["method"].dropna())):
        name = f"{task}/{method}"
        tr = trials[trials["study_name"] == name]
        agents = int((sweep["method"] == method).sum())
        complete, failed = (
            int((tr["state"] == "COMPLETE").sum()),
            int((tr["state"] == "FAIL").sum()),
        )
        target = (studies.get(name) or {}).get("target")
        unit = (
            "point" if method in GRID_AXES else "trial"
        )  # a grid's points; the TPE studies' trials
        if len(tr):
            text = f"{method}: {_count(complete, 'completed ' + unit)}"
            text += f" of target {_g(target)}" if target is not None else ""
            text += f" ({failed} failed)" if failed else ""
        else:
            text = f"{method}: trials {NOT_RECORDED}"
        parts.append(f"{text}, {_count(agents, 'agent')}")
    finals = runs[runs["phase"] == "final"]
    if len(finals):
        per = finals.groupby("method")["seed"].nunique()
        counts = sorted(set(per))
        parts.append(
            f"finals: {counts[0] if len(counts) == 1 else '/'.join(map(str, counts))} seeds × "
            f"{_count(len(per), 'method')} ({', '.join(ordered_methods(per.index))})"
        )
    return _row(
        "trials and agents",
        task,
        "; ".join(parts) or "no runs",
        "trials, studies' user_attrs.target, runs",
    )


def _seed_text(seeds: pd.Series) -> str:
    s = sorted({int(x) for x in seeds.dropna()})
    if not s:
        return "none"
    return f"{_count(len(s), 'seed')} in {_g(s[0])}..{_g(s[-1])}"


def _seed_rows(task: str, runs: pd.DataFrame, base: dict | None) -> list[dict[str, str]]:
    sweep, final = runs[runs["phase"] == "sweep"], runs[runs["phase"] == "final"]
    tuning = _seed_text(sweep["seed"])
    per_trial = (
        sweep.dropna(subset=["study_name", "trial_number"])
        .groupby(["study_name", "trial_number"])
        .size()
    )
    if len(per_trial):
        sizes = sorted(set(per_trial))
        tuning += f", {'/'.join(map(str, sizes))} per trial"
    if base is not None and "seed" in base:
        tuning += f" (drawn from study seed {_g(base['seed'])} and the trial)"
    rows = [
        _row(
            "tuning seeds", task, tuning if len(sweep) else "no sweep runs", "runs (phase 'sweep')"
        )
    ]
    if len(final):
        shared = set(final["seed"].dropna().astype(int)) & set(sweep["seed"].dropna().astype(int))
        text = _seed_text(final["seed"])
        text += (
            "; disjoint from the tuning seeds"
            if not shared
            else f"; {len(shared)} shared with the tuning seeds"
        )
        rows.append(_row("test seeds", task, text, "runs (phase 'final')"))
    else:
        rows.append(_row("test seeds", task, "no final runs", "runs (phase 'final')"))
    return rows


def _frozen_row(task: str, base: dict | None, grids: dict[str, dict]) -> dict[str, str]:
    frozen = (base or {}).get("frozen_base")
    texts = []
    if isinstance(frozen, dict) and frozen:
        for k, number in sorted(
            frozen.items(), key=lambda kv: int(kv[0]) if str(kv[0]).isdigit() else 0
        ):
            texts.append(f"trial #{_g(number)}, best of the first {k} completed baseline trials")
        source = f"{task}/baseline user_attrs.frozen_base"
    else:
        recorded = sorted(
            {
                (g.get("base_trial"), g.get("freeze_at"))
                for g in grids.values()
                if g.get("base_trial") is not None
            },
            key=str,
        )
        texts = [
            f"trial #{_g(n)}, best of the first {_g(k)} completed baseline trials"
            for n, k in recorded
        ]
        source = "grid studies' user_attrs.base_trial, freeze_at"
    if not texts:
        return _row("frozen base", task, NOT_RECORDED, "no grid study recorded one")
    return _row(
        "frozen base", task, "; ".join(texts) + " (values: base_hyperparameters.csv)", source
    )


def _final_rows(task: str, runs: pd.DataFrame, studies: dict[str, dict]) -> list[dict[str, str]]:
    """Per method, its finals' configuration, from the study of the kind of finals ``runs`` hold
    (``{task}/{method}``, or ``{task}/{method}@paper`` for paper-row finals: ``studies.paper_finals``)."""
    finals = runs[runs["phase"] == "final"]
    paper = bool(finals["study_name"].map(PF.is_paper_study).any())
    name = (lambda m: PF.study_name(task, m)) if paper else (lambda m: f"{task}/{m}")
    rows = []
    for method in ordered_methods(
        set(finals["method"].dropna())
        | {m for m in ALL_OUTER + ("baseline",) if "final_config" in (studies.get(name(m)) or {})}
    ):
        record = (studies.get(name(method)) or {}).get("final_config")
        if isinstance(record, dict):
            hp = record.get("hyperparameters") or {}
            values = _values(hp, method)
            value = f"{record.get('source', 'source ' + NOT_RECORDED)}" + (
                f"; {values}" if values else ""
            )
            source = f"{name(method)} user_attrs.final_config"
        else:
            used = sorted(
                {
                    _values(hp, method)
                    for hp in finals.loc[finals["method"] == method, "hyperparameters"]
                }
            )
            used = [u for u in used if u]
            value = f"{NOT_RECORDED} by a study" + (
                f"; the final runs use {' | '.join(used)}" if used else ""
            )
            source = "runs (phase 'final') hyperparameters"
        rows.append(_row("final configuration", f"{task} / {method}", value, source))
    return rows


def _hosts_row(task: str, hosts: pd.DataFrame | None) -> dict[str, str]:
    if hosts is None:
        return _row("hosts", task, NOT_RECORDED, "the storage has no workers table")
    mine = hosts[hosts["task"] == task]
    if not len(mine):
        return _row("hosts", task, NOT_RECORDED, "workers and leases")
    return _row("hosts", task, _hosts_text(mine), "workers.host of the leases' owners")


def _hosts_text(rows: pd.DataFrame) -> str:
    parts = []
    for host, group in rows.groupby(rows["host"].fillna(""), sort=True):
        units = group.groupby("kind")["units"].sum()
        work = ", ".join(
            _count(int(units[k]), *_UNIT_WORDS.get(k, (k, k + "s")))
            for k in ("trial", "grid", "final")
            if k in units
        )
        parts.append(
            f"{host}: {work}" if host else f"{NOT_RECORDED} (adopted or imported work: {work})"
        )
    return "; ".join(parts)


def wall_table(runs: pd.DataFrame | None) -> pd.DataFrame:
    """Per task and phase: agents, the sum of their ``wall_seconds`` (each agent carries its whole
    batch's wall time, so this counts a batch once per agent), and the batches, told apart by
    (study, created_at, wall_seconds), with their summed wall time."""
    rn = coerce_runs(runs)
    rn = rn[~rn["failed"] & rn["task"].notna() & rn["phase"].notna()].copy()
    rn["wall_seconds"] = pd.to_numeric(rn["wall_seconds"], errors="coerce")
    rows = []
    for (task, phase), g in rn.groupby(["task", "phase"], sort=True):
        secs = g["wall_seconds"].dropna()
        batches = g.dropna(subset=["wall_seconds"]).astype({"created_at": str, "study_name": str})
        batches = batches.drop_duplicates(["study_name", "created_at", "wall_seconds"])
        rows.append(
            {
                "task": task,
                "phase": phase,
                "agents": len(g),
                "agent_seconds": float(secs.sum()),
                "batches": len(batches),
                "batch_seconds": float(batches["wall_seconds"].sum()),
            }
        )
    return pd.DataFrame(rows, columns=list(WALL_COLUMNS))


def _wall_text(agents: int, agent_seconds: float, batches: int, batch_seconds: float) -> str:
    return (
        f"{duration(batch_seconds)} in {_count(batches, 'batch', 'batches')} "
        f"({duration(agent_seconds)} summed over {_count(agents, 'agent')})"
    )


def _wall_rows(wall: pd.DataFrame) -> list[dict[str, str]]:
    return [
        _row(
            "wall time",
            f"{r.task} / {r.phase}",
            _wall_text(r.agents, r.agent_seconds, r.batches, r.batch_seconds),
            "runs.wall_seconds, created_at",
        )
        for r in wall.itertuples(index=False)
    ]


def _same(per: pd.DataFrame, item: str, fallback: str) -> str:
    """One value of ``item`` over the tasks: the common one, else up to three with their tasks."""
    rows = per[per["item"] == item]
    groups: dict[str, list[str]] = {}
    for scope, value in zip(rows["scope"], rows["value"]):
        groups.setdefault(value, []).append(scope.partition(" / ")[0])
    if not groups:
        return NOT_RECORDED
    if len(groups) == 1:
        return next(iter(groups)) + (" (every task)" if len(rows) > 1 else "")
    if len(groups) <= 3:
        return " | ".join(f"{', '.join(tasks)}: {value}" for value, tasks in groups.items())
    return fallback


def _overview(
    tasks: list[str],
    runs: pd.DataFrame,
    per: pd.DataFrame,
    studies: dict[str, dict],
    hosts: pd.DataFrame | None,
    wall: pd.DataFrame,
    versions: Mapping[str, str | None],
) -> pd.DataFrame:
    see = "differs by task: see the per-task card"
    rows = []
    suites = runs.drop_duplicates("task").set_index("task")["suite"].to_dict() if len(runs) else {}
    by_suite: dict[str, list[str]] = {}
    for t in tasks:
        by_suite.setdefault(str(suites.get(t) or "unknown"), []).append(t)
    text = "; ".join(f"{', '.join(by_suite[s])} ({s})" for s in ordered_suites(by_suite))
    rows.append(
        _row(
            "tasks",
            "all",
            f"{_count(len(tasks), 'task')}: {text}" if tasks else "none",
            "runs, studies",
        )
    )
    for item in ("HPO method", "search space"):
        per_item = per[per["item"] == item]
        kinds = per_item["scope"].map(lambda s: str(s).partition(" / ")[2])
        for kind in ordered_methods(kinds):
            rows.append(
                _row(item, kind, _same(per_item[kinds == kind], item, see), "per-task card")
            )
        if not len(per_item):
            rows.append(_row(item, "all", NOT_RECORDED, "no study"))
    rows.append(
        _row("budget per agent", "all", _same(per, "budget per agent", see), "per-task card")
    )
    sweep, final = runs[runs["phase"] == "sweep"], runs[runs["phase"] == "final"]
    rows.append(
        _row(
            "tuning seeds",
            "all",
            _seed_text(sweep["seed"]) if len(sweep) else "no sweep runs",
            "runs (phase 'sweep')",
        )
    )
    if len(final):
        shared = set(final["seed"].dropna().astype(int)) & set(sweep["seed"].dropna().astype(int))
        text = _seed_text(final["seed"]) + (
            "; disjoint from every tuning seed"
            if not shared
            else f"; {len(shared)} shared with tuning seeds"
        )
    else:
        text = "no final runs"
    rows.append(_row("test seeds", "all", text, "runs (phase 'final')"))
    frozen = per[per["item"] == "frozen base"]
    rows.append(
        _row(
            "selected configurations",
            "all",
            f"frozen base recorded for {int((frozen['value'] != NOT_RECORDED).sum())} of {len(frozen)} tasks; "
            f"{_count(int((per['item'] == 'final configuration').sum()), 'final configuration')} (per-task card, "
            "base_hyperparameters.csv, outer_hyperparameters.csv)",
            "studies' user_attrs, runs",
        )
    )
    if hosts is None or not len(hosts):
        rows.append(_row("hosts", "all", NOT_RECORDED, "workers and leases"))
    else:
        rows.append(_row("hosts", "all", _hosts_text(hosts), "workers.host of the leases' owners"))
    rows.append(
        _row(
            "device",
            "all",
            f"{NOT_RECORDED} (no run or worker row holds the accelerator)",
            "runs, workers",
        )
    )
    recorded = sorted(
        {str(a["optuna_version"]) for a in studies.values() if a.get("optuna_version")}
    )
    rows.append(
        _row(
            "software",
            "recorded",
            f"optuna {', '.join(recorded)}" if recorded else NOT_RECORDED,
            "studies' user_attrs.optuna_version",
        )
    )
    installed = ", ".join(
        f"{p} {(versions or {}).get(p) or 'not installed'}" for p in VERSION_PACKAGES
    )
    rows.append(
        _row(
            "software",
            "report time",
            f"{installed} (installed where the report was made; the storage "
            "records no other version)",
            "the report's machine",
        )
    )
    if len(wall):
        for phase, g in wall.groupby("phase", sort=True):
            rows.append(
                _row(
                    "wall time",
                    phase,
                    _wall_text(
                        int(g["agents"].sum()),
                        float(g["agent_seconds"].sum()),
                        int(g["batches"].sum()),
                        float(g["batch_seconds"].sum()),
                    ),
                    "runs.wall_seconds, created_at",
                )
            )
        rows.append(
            _row(
                "wall time",
                "all",
                _wall_text(
                    int(wall["agents"].sum()),
                    float(wall["agent_seconds"].sum()),
                    int(wall["batches"].sum()),
                    float(wall["batch_seconds"].sum()),
                ),
                "runs.wall_seconds, created_at",
            )
        )
    else:
        rows.append(_row("wall time", "all", "no runs", "runs.wall_seconds"))
    return pd.DataFrame(rows, columns=list(CARD_COLUMNS))
