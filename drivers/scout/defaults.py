"""The Scout's defaults, defined once: the driver's, the bridge's, the fleet file's
(runtime/config.py) and the command line's all come from here.

Imports nothing, so a command can name them in its help without loading the driver.
"""

from __future__ import annotations

#: Ndirect's TCP port (a `socket://host` URL without a port means this one).
TCP_PORT = 65001
#: Serial line speed of a Scout (8N1); any rate it does not accept falls back to this one.
BAUD = 38400
#: The rates a Scout's serial line accepts (docs/protocol.md).
BAUD_RATES = (4800, 9600, 19200, 38400)
#: The order of the two wheels in pr/vm/sp/ac/mv: Nomadic's header takes the right wheel first,
#: carmen's driver sends the left first.
WHEEL_ORDERS = ("right-first", "left-first")
WHEEL_ORDER = "right-first"
#: Motion limits a run drives with unless the fleet file says otherwise: straight-line wheel
#: speed (m/s) and acceleration (m/s^2), in-place turn rate (rad/s) and angular acceleration
#: (rad/s^2).
SPEED_MPS = 0.3
ACCEL_MPS2 = 0.3
TURN_SPEED_RADPS = 1.0
TURN_ACCEL_RADPS2 = 1.0
