"""Study files: ``--config FILE`` (TOML) on every sweep command and ``plan`` gives the command's
options; flags on the command line override them; an unknown key or a broken file is refused with
one line before anything is opened; the example files parse for the pipeline."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer

from sweeper.commands.app import app
from tests.sweeper.conftest import TINY_SETS

ROOT = Path(__file__).resolve().parents[3]
EXAMPLES = sorted((ROOT / "examples" / "studies").glob("*.toml"))
SWEEPS = ("baseline", "coopt", "grid", "final", "pipeline", "plan")


def parsed(command: str, *args: str) -> dict:
    """The parameters ``sweeper COMMAND ARGS`` would run with (parsed, not run)."""
    group = typer.main.get_command(app)
    ctx = group.make_context("sweeper", [command, *args])  # type: ignore[attr-defined]
    sub = group.get_command(ctx, command)  # type: ignore[attr-defined]
    return sub.make_context(command, list(args), parent=ctx).params


@pytest.mark.parametrize("command", SWEEPS)
def test_every_sweep_command_takes_a_study_file_and_flags_override_it(command, tmp_path):
    study = tmp_path / "study.toml"
    study.write_text('task = "hopper"\npreset = "quick"\n')
    lead = ["outer-lr"] if command in ("coopt", "grid") else []
    params = parsed(command, *lead, "--config", str(study))
    assert params["task"] == "hopper" and params["preset"] == "quick"
    over = parsed(command, *lead, "--config", str(study), "--preset", "smoke")
    assert over["preset"] == "smoke" and over["task"] == "hopper"


def test_flag_names_and_lists_map_onto_the_options(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(
        'task = "maze"\nfreeze-at = 30\nwith = ["outer-adam"]\nset = ["num_envs=64"]\n'
        "trials = 40\njson = true\n"
    )
    params = parsed("pipeline", "--config", str(study), "--trials", "50")
    assert params["freeze_at"] == 30 and params["trials"] == 50  # the flag wins
    assert list(params["also"]) == ["outer-adam"] and list(params["sets"]) == ["num_envs=64"]
    assert params["as_json"] is True


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_the_example_study_files_parse_for_the_pipeline(example):
    params = parsed("pipeline", "--config", str(example))
    assert params["task"] == example.stem and params["preset"] in ("paper", "quick")


def test_a_study_file_runs_a_baseline_with_its_options(fake, cli, tmp_path):
    study = tmp_path / "study.toml"
    sets = ", ".join(f'"{s}"' for s in TINY_SETS)
    study.write_text(f'task = "cartpole"\npreset = "smoke"\ntrials = 2\nset = [{sets}]\n')
    url = f"sqlite:///{tmp_path / 'p.db'}"
    code, out = cli(
        "baseline", "--config", str(study), "--storage", url, "--quiet", "--trials", "3"
    )
    assert code == 0, out
    assert "3/3 complete trials" in out, out


@pytest.mark.parametrize(
    "text, said",
    [
        ('task = "cartpole"\nfreeze = 3\n', "freeze is not an option of `sweeper pipeline`"),
        ("task = \n", "is not TOML"),
    ],
)
def test_an_unknown_key_or_a_broken_file_is_refused_before_anything_is_opened(
    text, said, tmp_path, capsys, monkeypatch
):
    from sweeper.commands import app as app_module

    monkeypatch.setattr(app_module, "install_signal_handlers", lambda: None)
    study = tmp_path / "study.toml"
    study.write_text(text)
    url = f"sqlite:///{tmp_path / 'never.db'}"
    with pytest.raises(SystemExit) as exit_:
        app_module.main(["pipeline", "--config", str(study), "--storage", url])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and said in err and len(err.splitlines()) == 1, err
    if "not an option" in said:
        assert "allowed: chunk, freeze-at" in err, err
    assert not (tmp_path / "never.db").exists()


# -- the study file recorded with the study -----------------------------------------------------


def _study_file(tmp_path, name: str, trials: int, extra: str = "") -> Path:
    study = tmp_path / name
    sets = ", ".join(f'"{s}"' for s in TINY_SETS)
    study.write_text(
        f'task = "cartpole"\npreset = "smoke"\ntrials = {trials}\nset = [{sets}]\n{extra}'
    )
    return study


def _recorded(url: str, name: str = "cartpole/baseline") -> list[dict]:
    import optuna

    return optuna.load_study(study_name=name, storage=url).user_attrs.get("study_files", [])


def test_a_study_records_its_file_and_a_resume_with_another_records_it_beside(fake, cli, tmp_path):
    import hashlib

    url = f"sqlite:///{tmp_path / 's.db'}"
    first = _study_file(tmp_path, "study.toml", 2)
    assert cli("baseline", "--config", str(first), "--storage", url, "--quiet")[0] == 0
    (record,) = _recorded(url)
    text = first.read_text()
    assert record == {
        "path": str(first.resolve()),
        "sha256": hashlib.sha256(text.encode()).hexdigest(),
        "keys": ["preset", "set", "task", "trials"],
        "text": text,
    }
    # the same content again (a copy elsewhere too): nothing more is recorded
    copy = tmp_path / "copy.toml"
    copy.write_text(text)
    for f in (first, copy):
        assert cli("baseline", "--config", str(f), "--storage", url, "--quiet")[0] == 0
    assert len(_recorded(url)) == 1
    # an edited target resumes the study (its own options are checked as ever), recorded beside
    more = _study_file(tmp_path, "more.toml", 3)
    code, out = cli("baseline", "--config", str(more), "--storage", url, "--quiet")
    assert code == 0 and "3/3 complete trials" in out, out
    assert [r["path"] for r in _recorded(url)] == [str(first.resolve()), str(more.resolve())]
    # a file that changes what the study is refuses as the flags would, recording nothing
    other = _study_file(tmp_path, "other.toml", 3, 'pruner = "median"\n')
    code, out = cli("baseline", "--config", str(other), "--storage", url, "--quiet")
    assert code == 2 and "exists with pruner=" in out, out
    assert len(_recorded(url)) == 2
    # a study run without --config records nothing more
    assert (
        cli(
            "baseline",
            "--task",
            "cartpole",
            "--preset",
            "smoke",
            "--trials",
            "3",
            *sum((["--set", s] for s in TINY_SETS), []),
            "--storage",
            url,
            "--quiet",
        )[0]
        == 0
    )
    assert len(_recorded(url)) == 2


def test_a_pipeline_records_its_file_in_every_study_it_opens(fake, cli, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    study = _study_file(tmp_path, "study.toml", 2, "freeze-at = 2\nseeds = 2\n")
    code, out = cli("pipeline", "--config", str(study), "--storage", url, "--quiet")
    assert code == 0, out
    for name in ("baseline", "outer-lr", "outer-nesterov", "biased-init"):
        assert [r["path"] for r in _recorded(url, f"cartpole/{name}")] == [str(study.resolve())]


def test_status_shows_the_study_files_and_json_holds_their_text(fake, cli, tmp_path):
    import json

    url = f"sqlite:///{tmp_path / 's.db'}"
    first, more = _study_file(tmp_path, "a.toml", 2), _study_file(tmp_path, "b.toml", 3)
    for f in (first, more):
        assert cli("baseline", "--config", str(f), "--storage", url, "--quiet")[0] == 0
    code, out = cli("status", "--storage", url)
    assert code == 0, out
    lines = out.splitlines()
    at = lines.index("study files (--config; `sweeper status --json` has their text):")
    digest = _recorded(url)[-1]["sha256"][:12]
    assert lines[at + 1] == f"  {more.resolve()} (sha256 {digest}; keys: preset, set, task, trials)"
    assert lines[at + 2] == "    cartpole/baseline (1 earlier file)"
    code, out = cli("status", "--storage", url, "--json")
    (row,) = json.loads(out)
    assert [f["text"] for f in row["study_files"]] == [first.read_text(), more.read_text()]


def test_status_without_a_study_file_says_nothing_of_one(fake, cli, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    args = ["--task", "cartpole", "--preset", "smoke", "--trials", "1"]
    assert (
        cli(
            "baseline",
            *args,
            *sum((["--set", s] for s in TINY_SETS), []),
            "--storage",
            url,
            "--quiet",
        )[0]
        == 0
    )
    code, out = cli("status", "--storage", url)
    assert code == 0 and "study files" not in out, out


def test_a_study_file_too_large_to_record_is_refused(tmp_path, capsys, monkeypatch):
    from sweeper.commands import app as app_module

    monkeypatch.setattr(app_module, "install_signal_handlers", lambda: None)
    study = tmp_path / "big.toml"
    study.write_text('task = "cartpole"\n' + "# padding\n" * 8000)
    url = f"sqlite:///{tmp_path / 'never.db'}"
    with pytest.raises(SystemExit) as exit_:
        app_module.main(["baseline", "--config", str(study), "--storage", url])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and len(err.splitlines()) == 1, err
    assert (
        "bytes, which the studies would record whole; allowed: a study file of at most 65,536"
        in err
    )
    assert not (tmp_path / "never.db").exists()


def test_the_report_card_shows_each_studys_file_escaped():
    from analysis import card

    attrs = {
        "study_files": [
            {"path": "/a.toml", "sha256": "0" * 64, "keys": ["task"], "text": "x"},
            {
                "path": "/b\x1b[31m<b>.toml",
                "sha256": "f" * 64,
                "keys": ["task", "trials"],
                "text": "y",
            },
        ]
    }
    c = card.reproducibility_card(
        None, None, card.Provenance(studies={"cartpole/baseline": attrs, "cartpole/outer-lr": {}})
    )
    rows = c.per_task[c.per_task["item"] == "study file"]
    assert list(rows["scope"]) == ["cartpole / baseline"]  # a study without a file has no row
    assert list(rows["value"]) == [
        "/b[31m.toml (sha256 ffffffffffff; keys: task, trials); resumed with it after 1 other file"
    ]


@pytest.mark.integration
def test_the_report_of_a_study_file_pipeline_names_the_file(fake, cli, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    study = _study_file(tmp_path, "study.toml", 3, "freeze-at = 3\nseeds = 2\n")
    assert cli("pipeline", "--config", str(study), "--storage", url, "--quiet")[0] == 0
    out = tmp_path / "report"
    code, said = cli("report", "--storage", url, "--out", str(out), "--reps", "10")
    assert code == 0, said
    card = (out / "reproducibility_tasks.csv").read_text()
    digest = _recorded(url)[-1]["sha256"][:12]
    assert (
        f'study file,cartpole / baseline,"{study.resolve()} (sha256 {digest}; keys: freeze-at, '
        'preset, seeds, set, task, trials)",study_files'
    ) in card
    assert "study file" in (out / "index.html").read_text()
