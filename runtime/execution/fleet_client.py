"""The Scout client of one robot of a fleet: the fleet file's wheel order, track, baud and
deadlines, with the access the caller asks the robot's listener for (drivers/scout/access.py):
a run's link claims the robot, the pre-flight only looks."""

from __future__ import annotations

from drivers.scout.client import AccessRequest, ScoutClient
from runtime.config import RobotConfig, Timeouts


def scout_client(
    robot: RobotConfig, url: str, timeouts: Timeouts, access: AccessRequest
) -> ScoutClient:
    """The Scout client of one robot of a fleet at `url`, with the fleet's wheel order, track,
    baud and deadlines, asking the listener for `access`."""
    return ScoutClient(
        url,
        wheel_order=robot.wheel_order,
        track_width_m=robot.track_width_m,
        baud=robot.baud,
        reply_timeout_s=timeouts.reply_s,
        connect_timeout_s=timeouts.connect_s,
        name=robot.id,
        access_request=access,
    )
