"""The calibration's surrogate against analytic truths: residuals that are exactly quadratic are
fitted exactly and their least-squares minimum found; quantised residuals (steps, like a model whose
cells are maxima of encoder counts) still give the minimum of the smooth field underneath, where a
finite difference of the steps sees no slope; the design stays inside [0, 1]^p."""
import numpy as np
import pytest

from resetfx.experiments.response_surface import design_points, fit_surface, minimise

TRUE = np.array([0.42, 0.61, 0.37])


def _field(x):
    """Six cells whose residuals are linear in x: least squares at TRUE (a consistent system)."""
    A = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, -0.3], [0.5, 0.0, 1.0], [1.0, 1.0, 1.0], [0.3, -0.7, 0.2], [0.0, 0.4, 0.9]])
    return (np.atleast_2d(x) - TRUE) @ A.T


def test_a_quadratic_field_is_fitted_exactly_and_its_minimum_found():
    pts = design_points([0.5, 0.5, 0.5], 0.25)
    assert pts.shape == (15, 3) and np.all((pts >= 0) & (pts <= 1))
    s = fit_surface(pts, _field(pts), 0.25)
    assert s.lack_of_fit < 1e-12
    x = np.array([0.3, 0.7, 0.45])
    assert np.allclose(s.residuals(x), _field(x)[0], atol=1e-12)
    # the analytic Jacobian against a central difference of the surface
    h = 1e-6
    num = np.stack([(s.residuals(x + h * e) - s.residuals(x - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    assert np.allclose(s.jacobian(x), num, atol=1e-6)
    got = minimise(s, np.ones(6, dtype=bool), [s.center])
    assert np.allclose(got, TRUE, atol=1e-6)


def test_quantised_residuals_still_give_the_smooth_minimum():
    step = 0.02                                   # the jumps of a maximum of counts
    pts = design_points([0.5, 0.5, 0.5], 0.25)
    quantised = np.round(_field(pts) / step) * step
    s = fit_surface(pts, quantised, 0.25)
    assert 0.002 < s.lack_of_fit < step           # it sees the steps, and averages them
    got = minimise(s, np.ones(6, dtype=bool), [s.center])
    assert np.max(np.abs(got - TRUE)) < 0.03
    # the broken alternative: a forward difference of 0.005 on the steps sees no slope at all
    x = np.array([0.5, 0.5, 0.5]) + 0.001
    f0 = np.round(_field(x) / step) * step
    f1 = np.round(_field(x + [0.005, 0, 0]) / step) * step
    assert np.all(f1 == f0)


@pytest.mark.parametrize("center", [[0.0, 1.0], [0.05, 0.5], [1.0, 1.0]])
def test_the_design_keeps_its_size_inside_the_ranges(center):
    pts = design_points(center, 0.25)
    assert pts.shape == (9, 2) and np.all((pts >= 0) & (pts <= 1))
    assert np.allclose(pts.max(axis=0) - pts.min(axis=0), 0.5)


def test_one_unknown_has_enough_points_for_its_quadratic():
    pts = design_points([0.5], 0.2)
    assert pts.shape == (5, 1)
    r = (pts - 0.33) * np.array([[1.0, -2.0]])
    s = fit_surface(pts, r, 0.2)
    assert np.allclose(minimise(s, np.ones(2, dtype=bool), [s.center]), [0.33], atol=1e-6)
