"""Each CLI option declared once (sweeper/commands/options.py) and turned into its request by one
builder (``Where.of``) that the command line and the Python API share."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Annotated

import pytest
import typer
from typer.testing import CliRunner

from sweeper.commands import options
from sweeper.errors import UsageError
from sweeper.stages import requests
from sweeper.stages.requests import GridRequest, PipelineRequest, TuningRequest

ROOT = Path(__file__).resolve().parents[3]


def test_the_commands_declare_no_option_of_their_own():
    """app.py's commands name options.py's types; none builds a ``typer.Option`` inline."""
    tree = ast.parse((ROOT / "sweeper" / "commands" / "app.py").read_text())
    commands = [
        f
        for f in tree.body
        if isinstance(f, ast.FunctionDef)
        and any("command" in ast.unparse(d) for d in f.decorator_list)
    ]
    assert len(commands) == 12
    inline = [
        f"{f.name}:{n.lineno}"
        for f in commands
        for n in ast.walk(f)
        if isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute)
        and n.func.attr in ("Option", "Argument")
    ]
    assert not inline, f"typer.Option / Argument in sweeper/commands/app.py: {inline}"


def test_a_request_takes_each_field_by_name_and_leaves_the_rest():
    values = {"task": "cartpole", "sets": ["hidden_size=8"], "quiet": True, "yes": True}
    r = TuningRequest.of(values)
    assert (r.task, r.sets, r.trials) == ("cartpole", ("hidden_size=8",), 600)
    p = PipelineRequest.of({"task": "cartpole", "also": ["outer-adam"], "sets": {"a": 1}})
    assert p.also == ("outer-adam",) and p.sets == {"a": 1}
    assert (
        GridRequest.of({"task": "cartpole", "method": "outer-lr", "seeds": 3}).method == "outer-lr"
    )


def test_a_run_option_not_among_the_run_fields_is_refused(monkeypatch):
    with pytest.raises(UsageError, match="nope= is not allowed; allowed run options"):
        PipelineRequest.of({"task": "cartpole"}, {"nope": 1})
    monkeypatch.setattr(requests, "RUN_FIELDS", ("storage",))
    assert PipelineRequest.of({"task": "cartpole"}, {"storage": "sqlite:///x.db"}).storage == (
        "sqlite:///x.db"
    )


def test_run_options_are_added_to_a_command_after_its_own(monkeypatch):
    flag = Annotated[str | None, typer.Option("--flag", help="a run option")]
    monkeypatch.setattr(options, "RUN_OPTIONS", {"flag": (flag, None)})
    app = typer.Typer()
    seen: dict = {}

    @app.command()
    @options.run_options
    def command(task: options.Task, **run: object) -> None:
        seen.update(task=task, **run)

    @app.command()
    def other() -> None:
        pass

    result = CliRunner().invoke(app, ["command", "--task", "t", "--flag", "x"])
    assert result.exit_code == 0, result.output
    assert seen == {"task": "t", "flag": "x"}
    CliRunner().invoke(app, ["command", "--task", "t"])
    assert seen["flag"] is None


@pytest.mark.parametrize(
    "command, usage",
    [("export", "{OUT}"), ("import", "{PATH}"), ("coopt", "{METHOD}"), ("grid", "{METHOD}")],
)
def test_an_argument_is_named_in_capitals_in_the_usage_line(command, usage):
    from sweeper.commands.app import app as sweeper_app

    result = CliRunner().invoke(sweeper_app, [command, "--help"], env={"COLUMNS": "100"})
    first = next(x for x in result.output.splitlines() if "Usage:" in x)
    assert first.split()[-1] == usage, first
