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


@pytest.fixture
def saved(monkeypatch):
    """The figures the plots save, kept to look at (the file is still written)."""
    figures = []
    real = plots._save

    def keep(fig, path):
        figures.append(fig)
        return real(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return figures


def test_a_long_heatmap_title_is_wrapped_inside_the_figure(tmp_path, saved):
    matrix = pd.DataFrame([[0.1, 0.2], [0.5, 0.9]], index=[0.1, 0.5], columns=[0.2, 0.4])
    name = "Brax (hopper, walker2d, halfcheetah, ant, humanoid, humanoidstandup: 4 seeds)"
    plots.plot_heatmaps({name: matrix}, "outer-nesterov", "Outer-Nesterov", tmp_path / "h.png")
    (fig,) = saved
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    title = fig.axes[0].title
    box, page = title.get_window_extent(renderer), fig.bbox
    assert box.x0 >= page.x0 and box.x1 <= page.x1, (box, page)
    assert all(len(line) <= plots.PANEL_TITLE_CHARS for line in title.get_text().split("\n"))


def test_trial_axes_have_whole_numbers(tmp_path, saved):
    sweep = pd.DataFrame(
        {"task": ["hopper"] * 3, "number": [0, 1, 2], "value": [1.0, 3.0, 2.0]}
    ).assign(best_so_far=[1.0, 3.0, 3.0])
    plots.plot_baseline_sweep(sweep, ["hopper"], "Baseline", tmp_path / "b.png")
    (fig,) = saved
    ticks = fig.axes[0].get_xticks()
    assert len(ticks) and all(float(t).is_integer() for t in ticks), ticks
