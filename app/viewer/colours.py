"""Colours of the viewer: one distinct colour per robot, grey for what nobody does.

Robot ``i`` (in the order of the scenario's ``robots``) gets the hue
``h_i = (0.07 + i · (φ − 1)) mod 1`` with φ the golden ratio, so consecutive robots are
far apart on the colour wheel and any prefix of the sequence is well spread; saturation
and value cycle through three bands (``i mod 3``) so robots with close hues still differ.
The sequence depends only on ``i``: a robot keeps its colour whatever the plan.
"""

from __future__ import annotations

import colorsys

RGB = tuple[int, int, int]

UNASSIGNED: RGB = (150, 150, 150)
"""Tasks no robot is assigned to, and the robots with no task."""
OFFLINE: RGB = (70, 70, 74)
"""Robots that are offline (they stand still, shown dark and labelled "offline")."""
SELECTED: RGB = (255, 196, 0)
"""The selected robot's halo, its path and the outline of its tasks."""
OBSTACLE: RGB = (96, 88, 80)
GROUND: RGB = (236, 236, 232)

_GOLDEN = (5 ** 0.5 - 1) / 2  # φ − 1
_BANDS = ((0.85, 0.85), (0.65, 0.70), (0.95, 0.55))  # (saturation, value) for i mod 3


def robot_colour(i: int) -> RGB:
    """The colour of robot number ``i`` (0-based). O(1)."""
    if i < 0:
        raise ValueError(f"robot index {i} is negative")
    hue = (0.07 + i * _GOLDEN) % 1.0
    sat, val = _BANDS[i % 3]
    r, g, b = colorsys.hsv_to_rgb(hue, sat, val)
    return (round(r * 255), round(g * 255), round(b * 255))


def mix(colour: RGB, other: RGB, share: float) -> RGB:
    """``colour`` moved ``share`` (0..1) of the way to ``other``, per channel, rounded."""
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share {share} is not in [0, 1]")
    r, g, b = (round(a + (o - a) * share) for a, o in zip(colour, other))
    return (r, g, b)
