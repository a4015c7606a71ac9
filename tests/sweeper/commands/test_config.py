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
