# An example fleet file (micad-fleet/1) for the lab scene, driving the three simulated Scouts
# that `micad sim plans/scenes/lab.yaml` serves (robot i on TCP port 65001 + i):
#
#   micad sim plans/scenes/lab.yaml --cameras plans/rigs/lab.yaml --write-rig /tmp/sim-rig/lab.yaml &
#   micad run plans/examples/lab.yaml --fleet plans/fleets/lab-example.yaml --rig /tmp/sim-rig/lab.yaml
#
# (the `rig:` below names the shipped simulated cameras, which need the in-process world;
# `--rig` gives the run the cameras that `micad sim` serves over HTTP instead)
#
# For real Scouts, point each url at the robot: its serial line (/dev/ttyUSB0, COM3) or the
# `micad scout-bridge` on its computer (socket://10.0.0.11:65001). Two robots may not share an
# address, however it is spelled (127.1, localhost, 127.0.0.1 are one host; ports are numbers).
# Every key but format, robots and each robot's id and url is optional; docs/operator-guide.md
# describes them all. Units: metres, radians, seconds.
format: micad-fleet/1
robots:                        # exactly three; robot i drives the plan's robots[i]
  - {id: scout-1, url: "socket://127.0.0.1:65001"}
  - {id: scout-2, url: "socket://127.0.0.1:65002"}
  - {id: scout-3, url: "socket://127.0.0.1:65003"}
rig: ../rigs/lab.yaml          # the cameras (micad-rig/1), relative to this file
defaults:                      # every robot's settings unless the robot says otherwise
  wheel_order: right-first     # vm/pr wheel order (Nomadic's header: right wheel first)
  track_width_m: 0.345         # distance between the wheels
  limits: {speed_mps: 0.3, accel_mps2: 0.3, turn_speed_radps: 1.0, turn_accel_radps2: 1.0}
  # token_file: keys/scout.token  # the secret of bridges started with --token-file (chmod 600)
odometry:                      # uncertainty-disc growth per step (runtime/execution/uncertainty.py):
                               # the built-in fleet's model, the one the lab plan is certified
                               # with; a cruder one (e.g. 0.005 m per rad turned) makes the
                               # plan's large in-place turns use up the slack: the run pauses
  growth_per_m: 0.006          # m of error along the path per m driven
  growth_per_rad: 0.0005       # m the centre moves per rad turned in place (wheel mismatch)
  heading_per_rad: 0.02        # rad of heading error per rad turned (track width error)
  heading_per_m: 0.025         # rad of heading error per m driven (wheel mismatch, slip)
  initial_m: 0.0018            # placement error at the first step (>= the 1/10 in rounding)
  initial_heading_rad: 0.0035  # heading placement error at the first step (0.2 deg)
gating:
  budget_m: plan               # ask for a fix past this radius; `plan` = the plan's margin_m
  hard_cap_m: 0.1              # pause the run past this radius
timeouts:
  reply_s: 1.0                 # deadline of each request to a robot
  connect_s: 5.0               # deadline to open a robot's link
  heartbeat_s: 0.1             # state polled this often during motions (how soon a stop is seen)
  watchdog_s: 2                # Scout watchdog (whole seconds): stops a robot we lost
