# Simulated overhead IR rig of the `corridor` scene (see plans/scenes/corridor.yaml): cameras of
# 1280x1024 px, a lens of 85 deg nominal (pinhole) horizontal field of view with barrel distortion
# (98 x 80 deg through the distortion), looking down from about 3.2 m. The camera files are the
# design poses; the simulated cameras differ from them by a small seeded calibration error.
format: micad-rig/1
led_height_m: 0.45
beacons: corridor/beacons.yaml   # always-lit floor markers: every frame set checks each camera's pose against them
# the simulated Scouts carry their LEDs exactly at led_height_m and stand upright, so this rig declares
# no tolerance; a lab writes what it measured, or leaves the keys out for what a Scout's LED mount can
# do (2 mm, 0.002 rad: calibration/led_patterns.py)
led_height_tolerance_m: 0.0
lean_tolerance_rad: 0.0
robots:   # 5 IR LEDs on each robot's top, robot frame (m, x forward), all within 0.16 m
  - {id: scout-1, leds: [[0.117, -0.02], [-0.075, 0.09], [0.034, 0.13], [-0.004, -0.159], [0.136, 0.084]]}
  - {id: scout-2, leds: [[0.009, -0.104], [-0.046, 0.07], [-0.107, 0.03], [0.138, -0.039], [-0.117, -0.041]]}
  - {id: scout-3, leds: [[0.091, 0.015], [-0.028, -0.082], [-0.081, 0.138], [-0.075, -0.136], [0.065, -0.144]]}
cameras:
  - id: cam-1
    calibration: corridor/cam-1.yaml
    source: sim
    mount: [1.9, 2.5, 3.21, 0.0]   # x, y, height (m), yaw (rad) = 0 deg
    settings: {fps: 15, exposure_us: 2000}
  - id: cam-2
    calibration: corridor/cam-2.yaml
    source: sim
    mount: [5.0, 2.5, 3.2, 0.0]   # x, y, height (m), yaw (rad) = 0 deg
    settings: {fps: 15, exposure_us: 2000}
  - id: cam-3
    calibration: corridor/cam-3.yaml
    source: sim
    mount: [8.1, 2.5, 3.19, 0.0]   # x, y, height (m), yaw (rad) = 0 deg
    settings: {fps: 15, exposure_us: 2000}
