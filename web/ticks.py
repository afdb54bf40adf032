"""Numbers on the viewer's axes and sliders: where the ticks go, how many digits their labels get,
and how wide an axis must be to show them.

uPlot (drawn by viser) picks its own ticks and prints them with a fixed precision, so a narrow
range (a costate between 1.3761 and 1.3765) prints ``1.376`` four times, and an axis of fixed width
clips ``899.995``.  The ticks and their labels are computed here instead, from the axis's span, and
sent to uPlot as fixed splits and values (it takes arrays; a formatting function cannot cross the
websocket).  The digits follow the tick step, so labels of different ticks always differ.
"""

from __future__ import annotations

import math

#: Multiples of a power of ten a tick step may be (1, 2, 5: labels of a step need no more digits).
_MANTISSAS = (1.0, 2.0, 5.0, 10.0)
#: Average width of a digit of uPlot's axis font (12 px system-ui) and the room for the tick and gap.
CHAR_PX, AXIS_PAD_PX = 7.2, 18.0
#: Longest fixed-point label before scientific notation is considered.
FIXED_CHARS = 9


def nice_step(span: float, target: int = 10) -> float:
    """The step of 1, 2 or 5 times a power of ten that cuts ``span`` into about ``target`` parts."""
    if not (span > 0 and math.isfinite(span)):
        return 1.0
    raw = span / max(target, 1)
    power = 10.0 ** math.floor(math.log10(raw))
    for m in _MANTISSAS:
        if m * power >= raw * (1 - 1e-9):
            return m * power
    return 10.0 * power


def decimals(step: float) -> int:
    """Digits after the point that tell multiples of ``step`` (1, 2 or 5 x 10^k) apart."""
    return max(0, -math.floor(math.log10(step) + 1e-9))


def ticks(lo: float, hi: float, target: int = 5, margin: float = 0.0) -> tuple[list[float], list[str]]:
    """Tick positions inside ``[lo, hi]`` (none closer to an end than ``margin`` of the span) and
    their labels, all different."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [], []
    step = nice_step(hi - lo, target)
    inner_lo, inner_hi = lo + margin * (hi - lo), hi - margin * (hi - lo)
    first, last = math.ceil(inner_lo / step - 1e-9), math.floor(inner_hi / step + 1e-9)
    d = decimals(step)
    values = [round(k * step, d) if d <= 15 else k * step for k in range(first, last + 1)]  # 1.37576, not ...599
    if not values:  # a span narrower than one step inside the margins: its middle
        values = [(lo + hi) / 2]
    return values, labels(values, step)


def labels(values: list[float], step: float) -> list[str]:
    """``values`` (multiples of ``step``) as text with the digits the step needs: fixed point with
    thousands separators while that fits in :data:`FIXED_CHARS` (``1.375764``, ``40,000``), else
    whichever of fixed and scientific is shorter (``3e-09``, ``1.2e+07``)."""
    big = max((abs(v) for v in values), default=0.0)
    d = decimals(step)
    fixed = [_clean(f"{v + 0.0:,.{d}f}") for v in values]
    if max(map(len, fixed), default=0) <= FIXED_CHARS:
        return fixed
    digits = max(0, math.floor(math.log10(big)) - math.floor(math.log10(step) + 1e-9)) if big > 0 else 0
    sci = ["0" if v == 0 else _clean(f"{v:.{digits}e}") for v in values]
    return sci if max(map(len, sci)) < max(map(len, fixed)) else fixed


def _clean(text: str) -> str:
    """No minus sign on a zero (``-0.00`` is ``0.00``)."""
    if text.startswith("-") and not any(c in "123456789" for c in text.split("e")[0]):
        return text[1:]
    return text


def axis_width(texts: list[str], least: float = 40.0) -> float:
    """CSS pixels a y axis needs to show ``texts`` uncut."""
    return max(least, AXIS_PAD_PX + CHAR_PX * max((len(t) for t in texts), default=0))


def slider_range(t0: float, tf: float, parts: int = 1000) -> tuple[float, float, float, int]:
    """``(min, max, step, digits)`` of a time slider over ``[t0, tf]``: a step of 1, 2 or 5 x 10^k
    near a ``parts``-th of the span, the ends on multiples of it (``119.995987`` -> ``120``), and
    the digits the step needs."""
    if not (tf > t0):
        tf = t0 + 1.0
    step = nice_step(tf - t0, parts)
    d = decimals(step)
    lo = round(math.floor(t0 / step + 1e-9) * step, d)
    hi = round(math.ceil(tf / step - 1e-9) * step, d)
    return lo, hi, step, d
