"""When a motion has arrived, settled or stalled, and what the wire can resolve: one place that the
guarantee's rule (runtime/execution/gating.py) and the robot link (fleet_link.py) both read.

The Scout reports x and y in whole 1/10 in and the heading in whole 1/10 degree
(drivers/scout/protocol.py converts at the boundary); every threshold below is in metres,
radians or seconds and is derived from those resolutions where it depends on them.
"""

from __future__ import annotations

import math

from drivers.scout.protocol import TENTH_DEGREE_RAD, TENTH_INCH_M

#: One odometry tick (m) and one heading tick (rad) of the wire.
POSITION_RESOLUTION_M = TENTH_INCH_M
HEADING_RESOLUTION_RAD = TENTH_DEGREE_RAD

#: Arrival tolerance (m): a robot standing on its target reads up to one tick off on each axis.
#: A target nearer than this is reached: turning toward a point one tick away would turn by noise
#: (after a reconnection a robot 2.5 mm from its target turned 139 deg, drove 1 mm and turned
#: back).
ARRIVED_M = math.sqrt(2.0) * POSITION_RESOLUTION_M
#: Segments shorter than this are not driven (the same tolerance: shorter is arrived).
MIN_DRIVE_M = ARRIVED_M
#: A turn whose wheel arc (m) is below this rounds to pr(0, 0) on the wire: it is not sent.
MIN_TURN_ARC_M = 0.5 * POSITION_RESOLUTION_M

#: A motion whose remaining distance (angle) to its goal has not shrunk by STALL_PROGRESS_M
#: (STALL_PROGRESS_RAD) over this much robot time (the state packet's clock: simulated time in
#: the simulator) is stalled: the wheels push against something they cannot move (a Scout's
#: position loop never gives up).
STALL_S = 1.0
STALL_PROGRESS_M = 0.001
STALL_PROGRESS_RAD = 0.005
#: A stalled motion this close to its end is settled, not blocked: the wheels' position loop is
#: held off its last half millimetre by a contact (one wire tick of 1/10 in; 0.01 rad of turn).
SETTLED_M = POSITION_RESOLUTION_M
SETTLED_RAD = 0.01
#: A motion that ends farther than this many times its settled tolerance short of its goal (a
#: drive along its heading: the odometry's sideways drift is no stop), with no st of ours, was
#: stopped from outside (a Scout's position loop otherwise reaches its goal).
OUTSIDE_STOP_FACTOR = 4.0

#: Poll period (wall s) near a motion's predicted end, so its stop is seen soon (a state request
#: and its 48-byte reply take about 14 ms at 38400 baud, so a serial link keeps up).
END_POLL_S = 0.02
