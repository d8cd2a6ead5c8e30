"""Fig. 3 without holes: the insets fill the space the samples need, the kinds of sample gait the
atlas lacks are named as off the grid, and the axes carry the paper's symbols. A synthetic atlas
and synthetic strides: nothing is compiled."""

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr

from tcaacg_jax.hybrid.trajectory import Stride
from tcaacg_jax.plots.atlas import SAMPLE_KINDS, plot_atlas


@pytest.fixture(scope="module")
def atlas():
    dims, shape = ("r0", "trig"), (3, 3)
    data = {
        "status": np.zeros(shape, int),
        "period": np.ones(shape, int),
        "max_abs_eig": np.full(shape, 0.5),
        "pushoff_class": np.array([[0, 1, 2]] * 3),
    }
    coords = {"r0": [0.09, 0.10, 0.11], "trig": [-0.3, -0.25, -0.2]}
    return xr.Dataset({k: (dims, v) for k, v in data.items()}, coords=coords, attrs={"mode": "spring", "k": 100.0})


def _stride():
    t = np.linspace(0.0, 0.8, 9)
    phase = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2])
    force = np.where(phase < 2, 10.0 + t, np.nan)
    return Stride(t, -0.3 + t, 0.5 - t, 0.01 * t, force, force - 1, phase, t, 0.3, 0.4, 0.6, 0.8, 0, 2)


@pytest.mark.parametrize("labels", ["ac", "abc", "abcd", "d"])
def test_insets_fill_their_space_and_missing_kinds_are_named(atlas, labels):
    samples = [(label, 0.10, -0.25, _stride()) for label in labels]
    fig = plot_atlas(atlas, samples)
    main, *rest = fig.axes
    insets = [ax for ax in rest if ax.axison]
    assert len(insets) == len(labels)
    # a column for one or two samples, a 2 x 2 block for three or four
    columns = {round(ax.get_position().x0, 3) for ax in insets}
    assert len(columns) == (1 if len(labels) <= 2 else 2)
    note = " ".join(t.get_text() for ax in rest if not ax.axison for t in ax.texts)
    for label in SAMPLE_KINDS:
        assert (f"({label})" in note) == (label not in labels)
    assert main.get_xlabel() == "$r_0$ [m]" and main.get_ylabel() == r"$\theta_{trig}$ [rad]"
    assert all(SAMPLE_KINDS[label] in ax.get_title(loc="left") for label, ax in zip(labels, insets))
    plt.close(fig)
