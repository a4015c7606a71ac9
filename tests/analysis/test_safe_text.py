"""``analysis.safe_text``: markdown without links, CSV cells without formulas."""

import pandas as pd
import pytest

from analysis import safe_text


@pytest.mark.parametrize(
    "text",
    [
        "[x](javascript:alert(1))",
        "[x](  data:text/html,x)",
        "[x][r]\n[r]: vbscript:msgbox(1)",
        "\\[x](javascript:alert(1))",
        "[x](java\tscript:alert(1))",
        "<javascript:alert(1)>",
    ],
)
def test_a_link_in_markdown_from_the_storage_is_shown_as_text(text):
    out = safe_text.markdown(text)
    assert "](" not in out and "]:" not in out and "<javascript" not in out, out


@pytest.mark.parametrize("value", ["=1+2", "+x", "-2+3", "@SUM(A1)", "\t=1", "\r=1", "-cmd"])
def test_a_csv_text_cell_a_spreadsheet_would_run_gets_a_leading_quote(value):
    assert safe_text.spreadsheet_cell(value) == "'" + value


@pytest.mark.parametrize("value", [-1.5, -2, "-1.5", "-1e5", "+3", "ok", None, float("nan")])
def test_numbers_and_plain_text_are_left_as_they_are(value):
    out = safe_text.spreadsheet_cell(value)
    assert out is value or out == value


def test_a_frame_keeps_its_numeric_columns_and_neutralises_its_text():
    df = pd.DataFrame({"=name": ["=1+1", "ok"], "value": [-1.5, 2.0], "n": [-3, 4]})
    out = safe_text.spreadsheet(df)
    assert list(out.columns) == ["'=name", "value", "n"]
    assert list(out["'=name"]) == ["'=1+1", "ok"]
    assert out["value"].dtype == float and list(out["value"]) == [-1.5, 2.0]
    assert list(out["n"]) == [-3, 4]
    assert "-1.5" in out.to_csv(index=False)
    assert list(df["=name"]) == ["=1+1", "ok"]  # the input is not changed
