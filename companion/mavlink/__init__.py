"""MAVLink helpers shared by the companion runtime and the SITL stub.

Only protocol logic lives here; it builds pymavlink message objects but never
opens sockets, so both the stub and the companion wrap it in their own links.
"""

import os

# MAVLink 2 framing for every pymavlink import that follows (the team rule).
os.environ.setdefault("MAVLINK20", "1")
