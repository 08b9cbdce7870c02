"""Planner defaults the command line shows in its help without importing the planner (which
brings numpy, shapely and OMPL: `micad --help` starts in a fraction of a second)."""

#: How far inside its discs every target lies (m), unless the fleet/rig or --margin say otherwise.
DEFAULT_MARGIN_M = 0.01
