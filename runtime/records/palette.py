"""The colours of every picture and view: one colour per robot (by its index in the fleet) and
one for each other thing drawn, so that scout-1 is the same blue in `micad show`, `review --png`,
`fleet check --png`, `cameras preview`, the rerun World view and the rerun plots.

Colours are RGB here (rerun's order); `bgr` turns one into OpenCV's order for the PNGs. The robot
colours are the first three of matplotlib's tab10 (told apart by most colour-blind readers, and
visible on white paper and on the viewer's dark background); red is kept for problems
(rejected fixes, where a run stopped) so that no robot is mistaken for one.
"""

from __future__ import annotations

from collections.abc import Sequence

RGB = tuple[int, int, int]

#: Robots by fleet index: blue, green, orange.
ROBOTS: tuple[RGB, ...] = ((31, 119, 230), (44, 160, 44), (245, 130, 20))
PATH: RGB = (23, 190, 207)  # the object's planned path
OBJECT: RGB = (225, 200, 150)  # the object (believed / nominal)
OBSTACLE: RGB = (170, 170, 170)
TRUTH: RGB = (200, 80, 200)  # the simulator's ground truth
PROBLEM: RGB = (214, 39, 40)  # rejected fixes, strays, where a run stopped, robots not reached
BLOB: RGB = (255, 220, 0)  # a bright blob a camera saw
WORKSPACE: RGB = (120, 120, 120)
SLACK: RGB = (200, 200, 200)  # the slack a robot's uncertainty disc must fit in (plots)


def robot_rgb(index: int) -> RGB:
    """The colour of the robot at `index` in the fleet."""
    return ROBOTS[int(index) % len(ROBOTS)]


def robot_colors(robot_ids: Sequence[str]) -> dict[str, RGB]:
    """Robot id -> its colour, by the ids' order (the fleet's)."""
    return {rid: robot_rgb(i) for i, rid in enumerate(robot_ids)}


def bgr(color: Sequence[int]) -> tuple[int, int, int]:
    """An RGB colour in OpenCV's channel order."""
    r, g, b = (int(c) for c in color[:3])
    return (b, g, r)
