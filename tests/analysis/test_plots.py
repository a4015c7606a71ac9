import numpy as np
import pandas as pd
import pytest

from analysis import plots

PNG = b"\x89PNG\r\n\x1a\n"


def test_heatmap_renders_a_png_with_nan_cells(tmp_path):
    matrix = pd.DataFrame([[0.1, np.nan], [0.5, 0.9]], index=[0.1, 0.5], columns=[0.2, 0.4])
    path = plots.plot_heatmaps(
        {"ant": matrix}, "outer-nesterov", "Outer-Nesterov, Brax", tmp_path / "h.png"
    )
    data = path.read_bytes()
    assert path == tmp_path / "h.png" and data.startswith(PNG) and len(data) > 5000


@pytest.mark.integration
def test_aggregates_figure_renders(tmp_path):
    rows = [
        ("brax", m, metric, 0.5, 0.4, 0.6)
        for m in ("baseline", "outer-lr")
        for metric in ("median", "iqm", "mean", "optimality_gap")
    ]
    metrics = pd.DataFrame(rows, columns=["suite", "method", "metric", "point", "lower", "upper"])
    path = plots.plot_aggregates(metrics, ["brax"], {"brax": "Brax: 1 task"}, tmp_path / "a.png")
    assert path.read_bytes().startswith(PNG) and path.stat().st_size > 5000


def test_every_method_has_its_own_colour():
    colours = [
        plots.method_colour(m) for m in ("baseline", "outer-lr", "outer-nesterov", "biased-init")
    ]
    assert len(set(colours)) == 4
