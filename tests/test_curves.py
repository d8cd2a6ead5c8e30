"""Two-parameter continuation of period doublings in (r0, trig), k = 100: the period-1 branch
along r0 at trig = -0.19 doubles at r0 ~ 0.0659 and ~ 0.0826; the curves through both are
checked point by point with a one-parameter Newton (eigenvalue -1 to 1e-7), the
first through its start event, the second as it bends and ends on a pushoff-class switch.

Two compiled programs: the one-parameter corrector (continue_branch's, reused for the checks)
and the curve corrector (period 1, period doubling)."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc
from tcaacg_jax.analysis.continuation import _correct_jit, continue_branch
from tcaacg_jax.analysis.curves import bifurcation_curve, continue_two_param
from tcaacg_jax.hybrid.poincare import DEFAULT_CONFIG
from tcaacg_jax.plots.bifurcation import plot_boundaries

LINE = {"k": 100.0, "r0": 0.05, "trig": -0.19}
# find_gait's period-1 fixed point at r0 = 0.05 (to 7 digits; continue_branch refines it).
Q_START = np.array([0.6965143, 0.3562584, 0.5706576])


@pytest.fixture(scope="module")
def line():
    p = tc.Params(**LINE)
    return p, continue_branch(p, "r0", 0.09, q0=Q_START, switch=False)


@pytest.fixture(scope="module")
def doublings(line):
    return [e for e in line[1].events if e.type == "period_doubling"]


def assert_period_doubling(point, tol=1e-7):
    """A one-parameter Newton on G(q) = q at the point's (r0, trig) gives an eigenvalue -1.

    The Newton is ``continuation.correct`` at a fixed parameter (tangent e_4, p_from = p_to):
    the program continue_branch compiled already (``tc.fixed_point`` would be one more
    compiled program, about a minute of the test's time), independent of the curve's own
    corrector (no test function, no second derivatives)."""
    p = tc.Params(k=100.0, r0=point.values[0], trig=point.values[1])
    c = _correct_jit(jnp.asarray(np.r_[point.q, 0.0]), jnp.eye(4)[3], p, p, 1, DEFAULT_CONFIG, 1e-10, 8)
    assert bool(c.converged)
    assert np.max(np.abs(np.asarray(c.x[:3]) - point.q)) < 1e-7
    eigenvalues = np.linalg.eigvals(np.asarray(c.jacobian)[:, :3] + np.eye(3))
    assert np.min(np.abs(eigenvalues + 1)) < tol, (point.values, eigenvalues)


@pytest.mark.slow
def test_r0_line_has_two_period_doublings(doublings):
    np.testing.assert_allclose([e.value for e in doublings], [0.0659, 0.0826], atol=2e-4)


@pytest.fixture(scope="module")
def first_curve(line, doublings):
    return bifurcation_curve(line[0], doublings[0], "r0", (0.05, 0.09), "trig", (-0.25, -0.15))


@pytest.mark.slow
def test_first_curve_spans_the_trig_range_with_an_eigenvalue_minus_one(first_curve):
    c = first_curve
    assert [c.ends[d]["reason"] for d in ("backward", "forward")] == ["range_edge", "range_edge"]
    v = c.values()
    np.testing.assert_allclose([v[0, 1], v[-1, 1]], [-0.25, -0.15], atol=1e-12)
    assert np.all(np.diff(v[:, 1]) > 0)
    for i in (0, len(c.points) // 3, c.start + 1, len(c.points) - 1):
        assert_period_doubling(c.points[i])
    json.dumps(c.as_dict())


@pytest.mark.slow
def test_curve_passes_through_its_start_event(first_curve, doublings):
    start, event = first_curve.points[first_curve.start], doublings[0]
    np.testing.assert_allclose(start.values, (event.value, -0.19), atol=1e-8)
    np.testing.assert_allclose(start.q, event.point.q, atol=1e-7)


@pytest.mark.slow
def test_second_curve_bends_and_ends_on_a_class_switch(line, doublings):
    """Below trig ~ -0.26 the second doubling moves to larger r0; near trig -0.375 the spring
    stops extending in single support and the curve ends (the map is only piecewise smooth)."""
    both = continue_two_param(line[0], line[1], "trig", -0.45, -0.15)
    assert len(both.curves) == 2 and not both.skipped
    c = both.curves[1]
    assert c.ends["forward"]["reason"] == "range_edge"
    assert c.ends["backward"]["reason"] == "step_floor" and "non-smooth" in c.ends["backward"]["detail"]
    v = c.values()
    assert -0.38 < v[0, 1] < -0.37 and v[0, 0] > 0.087
    for i in (0, len(c.points) // 4):
        assert_period_doubling(c.points[i])
    json.dumps(both.as_dict())

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    plot_boundaries(ax, both)
    assert len(ax.get_lines()) == 2
    assert [h.get_label() for h in ax.get_legend_handles_labels()[0]] == ["PD"]
    plt.close(fig)
