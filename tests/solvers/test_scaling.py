"""Automatic scales of states and controls (solvers.scaling.auto_scale)."""

import numpy as np
import pytest

from solvers.scaling import auto_scale


@pytest.mark.parametrize("noise", [0.0, 0.1 + 0.2 - 0.3, -2e-17, 1e-13])
def test_a_guess_of_rounding_noise_scales_like_zero(noise):
    """A guess computed as 2e-17 instead of 0 must not give a scale of 2e-17 (or 0.1 of the bounds)."""
    assert auto_scale(-np.inf, np.inf, np.array([noise, 0.0])) == 1.0
    assert auto_scale(0.0, 50.0, np.array([noise])) == 50.0


def test_the_guess_size_within_a_tenth_of_the_bounds():
    assert auto_scale(-100.0, 100.0, np.array([3.0, -40.0])) == 40.0
    assert auto_scale(-100.0, 100.0, np.array([0.5])) == pytest.approx(10.0)
    assert auto_scale(0.0, 10.0, np.array([1e4])) == 10.0


def test_no_bounds_the_guess_size():
    assert auto_scale(-np.inf, np.inf, np.array([1e-6, -3e-6])) == pytest.approx(3e-6)
    assert auto_scale(-np.inf, np.inf, np.array([])) == 1.0
