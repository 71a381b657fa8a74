"""The kappa picture's set margins hold what it draws (matplotlib's own text extents, and
the PNG's outermost pixels) for plans at the ends of what its axes show."""

import io

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from fieldplan.planner import plots


def _kappa_data(n_legs, length_m, kappa_max, icr_min_m):
    s = np.linspace(0.0, length_m, 800)
    legs = []
    for i in range(n_legs):
        s0 = i * length_m
        phase = np.linspace(0.0, 1.0, 800)
        kappa = np.exp(np.log(kappa_max) * phase)                  # 1 .. kappa_max
        icr = np.exp(np.log(icr_min_m) + np.log(plots.ICR_STRAIGHT_M / icr_min_m) * phase)
        legs.append({"index": i, "s0": s0, "s": s0 + s, "kappa": kappa, "icr_m": plots.turning_icr(icr)})
    return {"legs": legs, "kappa_limit": 14.4, "d_min_m": 0.3, "legs_total": n_legs}


@pytest.mark.parametrize("n_legs, length_m, kappa_max, icr_min_m", [
    (2, 30.0, 9.0, 0.88),          # the small example's
    (40, 800.0, 2e4, 0.01),        # a long survey: distances of five digits, kappa to 1e4, ICR to 1 cm
    (1, 5.0, 1.5, 50.0),           # one short leg within a decade
])
def test_kappa_picture_margins_hold_what_it_draws(n_legs, length_m, kappa_max, icr_min_m):
    d = _kappa_data(n_legs, length_m, kappa_max, icr_min_m)
    fig = plots.kappa_figure(d)
    renderer = FigureCanvasAgg(fig).get_renderer()
    drawn = fig.get_tightbbox(renderer)                           # inches: every artist's extent
    w, h = fig.get_size_inches()
    assert drawn.x0 >= 0.0 and drawn.y0 >= 0.0 and drawn.x1 <= w and drawn.y1 <= h, (drawn, w, h)
    png = Image.open(io.BytesIO(plots.draw_kappa(d))).convert("L")
    assert png.size == (round(w * fig.dpi), round(h * fig.dpi))
    a = np.asarray(png)
    frame = np.concatenate([a[:2].ravel(), a[-2:].ravel(), a[:, :2].ravel(), a[:, -2:].ravel()])
    assert frame.min() == 255                                     # nothing cut at the edges
