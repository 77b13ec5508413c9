"""Corner, axle and side names, the one place they are spelled (seed 002 Appendix B order).

Corners ``fl fr rl rr`` (front/rear, left/right), in that order everywhere an array has a corner axis.
"""

from __future__ import annotations

CORNERS = ("fl", "fr", "rl", "rr")
AXLES = ("front", "rear")
AXLE_CORNERS: dict[str, tuple[str, str]] = {"front": ("fl", "fr"), "rear": ("rl", "rr")}
SIDE_CORNERS: dict[str, tuple[str, str]] = {"left": ("fl", "rl"), "right": ("fr", "rr")}
SPRUNG_POINTS = (*CORNERS, "front", "rear")
"""Sprung-mass accelerometer points: the four corners and the front and rear centre line (seed 002 eqs
13-14)."""


def axle_of(corner: str) -> str:
    """``front`` or ``rear`` for a corner ``fl fr rl rr`` (or an axle name)."""
    return "front" if corner[0] == "f" else "rear"


def side_of(corner: str) -> str:
    """``left`` or ``right`` for a corner ``fl fr rl rr``."""
    return "left" if corner[1] == "l" else "right"
