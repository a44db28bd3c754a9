"""Ranges in scene files: a fixed number, [low, high] drawn uniformly, or {log = [low, high]} drawn log-uniformly.

A log range spreads draws evenly over orders of magnitude, as a parameter
that spans glassy 5 mm waves to 0.8 m swell needs: uniformly, 95% of such
draws would be rougher than 4 cm.
"""

from __future__ import annotations

import math

import numpy as np

LOG_KEY = "log"


def is_number(v) -> bool:
    """A finite int or float, not a bool (TOML's true is not 1)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def range_problem(value) -> str | None:
    """None when value is a valid range, else what is allowed (for a one-line error)."""
    if is_number(value):
        return None
    if isinstance(value, list) and len(value) == 2 and all(is_number(v) for v in value) and value[0] <= value[1]:
        return None
    if isinstance(value, dict) and set(value) == {LOG_KEY}:
        ends = value[LOG_KEY]
        if isinstance(ends, list) and len(ends) == 2 and all(is_number(v) for v in ends) and 0 < ends[0] <= ends[1]:
            return None
        return "{log = [low, high]} with 0 < low <= high"
    return "a number, a range [low, high] with low <= high, or {log = [low, high]} with 0 < low <= high"


def range_ends(value) -> tuple[float, float]:
    """The smallest and largest value a valid range can draw."""
    if isinstance(value, dict):
        low, high = value[LOG_KEY]
    elif isinstance(value, list):
        low, high = value
    else:
        low = high = value
    return float(low), float(high)


def draw_range(rng: np.random.Generator, value):
    """One draw of a valid range; a fixed number is returned as it is and draws nothing."""
    if isinstance(value, dict):
        low, high = value[LOG_KEY]
        return float(math.exp(rng.uniform(math.log(low), math.log(high))))
    if isinstance(value, list):
        return float(rng.uniform(value[0], value[1]))
    return value
