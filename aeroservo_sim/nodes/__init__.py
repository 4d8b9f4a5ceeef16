"""ROS 2 nodes of aeroservo_sim (plant, controller, disturbance, recorder) and their helpers."""

from ..runtime import startup as _startup

_startup.mark('node', 'interpreter up')    # (bench/start.py; nothing without its trace)
