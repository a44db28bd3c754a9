"""Ranges in scene files: a fixed number, [low, high] drawn uniformly, {log = [low, high]} drawn log-uniformly,
or {mix = [range, ...]}: one of its ranges, picked with equal chance, then drawn from.

A log range spreads draws evenly over orders of magnitude, as a parameter
that spans glassy 5 mm waves to 0.8 m swell needs: uniformly, 95% of such
draws would be rougher than 4 cm. A mix gives a distribution two populations,
such as a vessel's camera held at the horizon and a drone's looking down;
repeating a range weights it.
"""

from __future__ import annotations

import math

import numpy as np

LOG_KEY = "log"
MIX_KEY = "mix"


def is_number(v) -> bool:
    """A finite int or float, not a bool (TOML's true is not 1)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def range_problem(value) -> str | None:
    """None when value is a valid range, else what is allowed (for a one-line error)."""
    if isinstance(value, dict) and set(value) == {MIX_KEY}:
        parts = value[MIX_KEY]
        if isinstance(parts, list) and parts and not any(simple_range_problem(part) for part in parts):
            return None
        return "{mix = [range, ...]}: one or more numbers, [low, high] or {log = [low, high]} ranges"
    return simple_range_problem(value)


def simple_range_problem(value) -> str | None:
    """range_problem for everything but a mix (a mix of mixes is refused: it would only reweight)."""
    if is_number(value):
        return None
    if isinstance(value, list) and len(value) == 2 and all(is_number(v) for v in value) and value[0] <= value[1]:
        return None
    if isinstance(value, dict) and set(value) == {LOG_KEY}:
        ends = value[LOG_KEY]
        if isinstance(ends, list) and len(ends) == 2 and all(is_number(v) for v in ends) and 0 < ends[0] <= ends[1]:
            return None
        return "{log = [low, high]} with 0 < low <= high"
    return (
        "a number, a range [low, high] with low <= high, {log = [low, high]} with 0 < low <= high, "
        "or {mix = [range, ...]}"
    )


def range_ends(value) -> tuple[float, float]:
    """The smallest and largest value a valid range can draw."""
    if isinstance(value, dict) and MIX_KEY in value:
        ends = [range_ends(part) for part in value[MIX_KEY]]
        return min(low for low, _ in ends), max(high for _, high in ends)
    if isinstance(value, dict):
        low, high = value[LOG_KEY]
    elif isinstance(value, list):
        low, high = value
    else:
        low = high = value
    return float(low), float(high)


def draw_range(rng: np.random.Generator, value):
    """One draw of a valid range; a fixed number is returned as it is and draws nothing."""
    if isinstance(value, dict) and MIX_KEY in value:
        parts = value[MIX_KEY]
        return draw_range(rng, parts[int(rng.integers(len(parts)))])
    if isinstance(value, dict):
        low, high = value[LOG_KEY]
        return float(math.exp(rng.uniform(math.log(low), math.log(high))))
    if isinstance(value, list):
        return float(rng.uniform(value[0], value[1]))
    return value
