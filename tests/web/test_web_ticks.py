"""The numbers on the viewer's axes and slider (web.ticks), the panels' axes built from them, and
labels of several solutions stacked (web.layout.stacked)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from web.layout import stacked
from web.panels import TIME_LABEL, PanelData, panel_axes
from web.ticks import axis_width, decimals, labels, nice_step, slider_range, ticks


@pytest.mark.parametrize("lo, hi, expected", [
    # issue 21: a costate between 1.375760 and 1.375765 printed 1.376 four times
    (1.37576, 1.375765, ["1.375760", "1.375761", "1.375762", "1.375763", "1.375764", "1.375765"]),
    (-0.1, 40500, ["0", "10,000", "20,000", "30,000", "40,000"]),
    (899.99, 900.001, ["899.990", "899.995", "900.000"]),
    (-1, 1, ["-1.0", "-0.5", "0.0", "0.5", "1.0"]),
    (1e-9, 7e-9, ["2e-09", "4e-09", "6e-09"]),
    (1e7, 5e7, ["1e+07", "2e+07", "3e+07", "4e+07", "5e+07"]),
    (-0.5e-3, 0.5e-3, ["-0.0004", "-0.0002", "0.0000", "0.0002", "0.0004"]),
])
def test_tick_labels_have_the_digits_of_the_span(lo, hi, expected):
    values, texts = ticks(lo, hi)
    assert texts == expected
    assert all(lo <= v <= hi for v in values)


def test_tick_labels_never_repeat_and_stay_short():
    rnd = random.Random(21)
    for _ in range(2000):
        centre = rnd.choice([0.0, 1.0, -3.0, 900.0, 4e5, 1.3757]) * 10 ** rnd.uniform(-3, 3)
        span = abs(centre or 1.0) * 10 ** rnd.uniform(-9, 1)
        values, texts = ticks(centre - span / 2, centre + span / 2)
        assert 1 <= len(values) <= 11, (centre, span, texts)
        assert len(set(texts)) == len(texts), (centre, span, texts)
        assert max(map(len, texts)) <= 16, (centre, span, texts)  # (the axis is made as wide)
        assert not any(t.startswith("-") and float(t.replace(",", "")) == 0 for t in texts), texts


def test_steps_are_one_two_or_five_times_a_power_of_ten():
    assert nice_step(30_000, 10) == 5000 and nice_step(120, 6) == 20 and nice_step(0.0) == 1.0
    assert [decimals(s) for s in (100, 1, 0.5, 0.02, 1e-6)] == [0, 0, 1, 2, 6]
    assert labels([-0.0, 0.5], 0.5) == ["0.0", "0.5"]


def test_an_axis_is_as_wide_as_its_longest_label():
    assert axis_width(["1.375760"]) > axis_width(["0", "50"]) >= 40
    assert axis_width(["899.995"]) >= 18 + 7 * 7  # issue 21: 64 px cut 899.995


@pytest.mark.parametrize("t0, tf, expected", [
    (0.0, 119.995987, (0.0, 120.0, 0.2, 1)),  # issue 21: the slider ended at 119.995987
    (0.0, 0.980435, (0.0, 0.981, 0.001, 3)),
    (73.1648, 119.816, (73.15, 119.85, 0.05, 2)),
    (5.0, 5.0, (5.0, 6.0, 0.001, 3)),  # no span: one second
])
def test_slider_ends_are_rounded_to_its_step(t0, tf, expected):
    lo, hi, step, digits = slider_range(t0, tf)
    assert (lo, hi, step, digits) == pytest.approx(expected)
    assert lo <= t0 and hi >= max(tf, t0 + 1e-9) and hi - max(tf, t0 + 1.0 * (tf <= t0)) < step + 1e-12
    assert f"{hi:.{digits}f}" == f"{expected[1]:.{expected[3]}f}"


def test_panel_axes_label_time_and_fit_the_ticks():
    x = np.linspace(0.0, 119.995987, 50)
    panel = PanelData(group="costates", name="x", title="λ_x", x=x, ys=[np.full(50, 1.3757625)], series=[],
                      y_range=(1.37576, 1.375765))
    ax, ay = panel_axes(panel)
    assert ax["label"] == TIME_LABEL == "t [s]"
    assert ax["values"] == ("0", "20", "40", "60", "80", "100") and len(ax["splits"]) == 6
    assert len(set(ay["values"])) == len(ay["values"]) == len(ay["splits"]) == 6
    assert ay["size"] == axis_width(list(ay["values"]))


def test_labels_at_one_place_stack_and_others_stay():
    start = np.array([1.0, 2.0, 3.0])
    taken = [start, start + [0.001, 0, 0], np.array([5.0, 5.0, 5.0])]
    assert np.allclose(stacked(start, taken, spacing=0.3, near=0.05), [1.0, 2.0, 3.6])
    assert np.allclose(stacked(np.array([9.0, 9.0, 9.0]), taken, spacing=0.3, near=0.05), [9.0, 9.0, 9.0])
    assert math.isclose(stacked(start, [], 0.3, 0.05)[2], 3.0)
