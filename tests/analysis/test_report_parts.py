"""The report's parts (``analysis.writer``, ``analysis.context``, ``analysis.sections``) on their
own: one signature per section, a frozen context, the writer's guarded steps and safe paths."""

import dataclasses
import inspect
from pathlib import Path

import pandas as pd
import pytest

from analysis import context, report
from analysis.sections import SECTIONS
from analysis.writer import Writer, inside, slug


def test_every_section_has_one_signature_and_a_unique_name():
    names = [s.name for s in SECTIONS]
    assert len(names) == len(set(names))
    for step in SECTIONS:
        assert list(inspect.signature(step.build).parameters) == ["ctx", "w"], step.name


def test_the_context_is_frozen_and_derived_once(tmp_path):
    w = Writer(tmp_path)
    ctx = context.load(w, None, None, None, None, False, "auto", None, 10, 0, None)
    assert w.missing == ["no runs at all: the database is empty"]
    assert ctx.suites == {} and ctx.grid_points == {} and ctx.importances is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        ctx.seed = 1  # type: ignore[misc]


def test_a_failing_step_is_listed_as_missing_and_gives_its_default(tmp_path):
    w = Writer(tmp_path)

    def fail() -> int:
        raise RuntimeError("boom")

    assert w.compute("widget", fail, 7) == 7
    assert w.missing == ["error while making the widget: RuntimeError: boom"]


def test_two_steps_fill_one_section_of_a_title(tmp_path):
    w = Writer(tmp_path)
    first = w.section("Aggregate performance", "intro")
    assert w.section("Aggregate performance") is first and first.intro == "intro"
    assert len(w.sections) == 1


def test_names_from_rows_stay_inside_the_report_folder(tmp_path):
    assert slug("x/../../elsewhere") == "x_elsewhere"
    path = inside(tmp_path, "figures", "../../evil.png")
    assert path.parent == tmp_path / "figures" and path.name == "evil.png"


def test_the_public_names_stay_importable_from_analysis_report():
    for name in ("write_report", "ReportSummary", "slug", "inside", "replace_file", "FIGURES_DIR"):
        assert hasattr(report, name)
    assert report._failed_trial_notes(pd.DataFrame()) == []
    assert isinstance(report.FIGURES_DIR, str) and not Path(report.FIGURES_DIR).is_absolute()
