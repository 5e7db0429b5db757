"""The figures' fixed margins hold every text: tick labels of errors from 1e-4 to 3, positions up to 30."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim.xy import plots
from cosim.xy.names import position, reference


def circle_tracked_with_error(error: float, radius: float) -> pd.DataFrame:
    t = np.linspace(0.0, 10.0, 2001)
    x, y = radius * np.cos(t), radius * np.sin(t)
    return pd.DataFrame({"time": t, reference("x"): x, reference("y"): y,
                         position("x"): x + error * np.sin(t / 0.1), position("y"): y - error * np.cos(t / 0.14)})


@pytest.mark.parametrize("error, radius", [(1e-4, 1.0), (1e-3, 1.0), (3.0, 1.0), (0.5, 30.0)])
@pytest.mark.parametrize("draw", [plots.axes_plot, plots.contour_plot], ids=["axes", "contour"])
def test_every_text_of_a_figure_lies_inside_it(draw, error, radius, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    seen = {}
    savefig = Figure.savefig

    def measured(figure, *args, **kwargs):
        figure.canvas.draw()
        seen["bounds"], seen["size"] = figure.get_tightbbox(figure.canvas.get_renderer()), figure.get_size_inches()
        return savefig(figure, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", measured)
    draw(circle_tracked_with_error(error, radius), tmp_path / "figure.png", "a_scenario_name")
    bounds, (width, height) = seen["bounds"], seen["size"]
    assert 0 <= bounds.x0 and bounds.x1 <= width and 0 <= bounds.y0 and bounds.y1 <= height, (bounds, width, height)


def test_a_figure_is_written_lossless_with_the_fast_compression_and_closed(tmp_path):
    """``save_png`` trades file size for time only: the pixels are those of matplotlib's default PNG."""
    from PIL import Image

    plt = plots.pyplot()
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot(np.linspace(0, 1, 500), np.sin(np.linspace(0, 30, 500)))
    fig.savefig(tmp_path / "default.png", dpi=80, format="png")
    assert plots.save_png(fig, tmp_path / "fast.png", dpi=80) == tmp_path / "fast.png"
    assert not plt.fignum_exists(fig.number)
    with Image.open(tmp_path / "default.png") as default, Image.open(tmp_path / "fast.png") as fast:
        assert fast.size == default.size and fast.tobytes() == default.tobytes()
    assert (tmp_path / "fast.png").read_bytes() != (tmp_path / "default.png").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["default.png", "fast.png"]     # no temporary left
