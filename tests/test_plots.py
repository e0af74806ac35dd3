"""Plotting writes real images at the requested size and never switches matplotlib's backend."""

from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.image import imread

from wdpss_opt.aero import AeroModel, plot_coefficients
from wdpss_opt.plots import figure, save


def test_figure_saved_at_its_size_and_backend_untouched(tmp_path):
    before = matplotlib.get_backend()
    fig, ax = figure(figsize=(4, 3))
    ax.plot([0, 1], [0, 1])
    img = imread(save(fig, tmp_path / "sub" / "a.png", dpi=50))
    assert img.shape[:2] == (150, 200)
    assert matplotlib.get_backend() == before


def test_aero_plot_draws_the_curves(tmp_path):
    before = matplotlib.get_backend()
    img = imread(plot_coefficients(AeroModel.from_file(), tmp_path / "aero.png"))
    assert img.shape[:2] == (1320, 880)  # 8 x 12 inches at 110 dpi: three panels (damping)
    # not a blank canvas: many pixels are neither white nor the shading grey
    coloured = np.mean(np.ptp(img[..., :3], axis=2) > 0.2)
    assert coloured > 0.005
    assert matplotlib.get_backend() == before
