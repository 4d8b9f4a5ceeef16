"""The node graph as processes: what ``aeroservo-sim run`` and ``demo`` start, watch and stop.

Modules
-------
launcher
    Start the plant, controller, disturbance and recorder nodes as separate processes (where
    ``ros2 launch`` is not available), wait for the run's end and tear down in reverse order.
control
    A client of a running graph: the plant's pause / step / reset and any node's parameters
    (``aeroservo-sim pause | resume | step | reset | param``).

Entry point: :func:`launcher.run_graph` with a :class:`launcher.RunRequest`.
"""
