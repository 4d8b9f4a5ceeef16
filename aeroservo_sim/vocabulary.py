"""The named choices of aeroservo_sim, defined once for the core, the CLI, the nodes and the bags.

Every option that takes one of a few words (a mode, a backend, a status) takes it from here, so
the CLI's ``choices=``, a node's parameter check, the status a node writes and the reader of a
bag agree. This module imports nothing.
"""

__all__ = ['MODES', 'SWITCHING_MODES', 'BACKENDS', 'BATCH_BACKENDS', 'RELIABILITIES',
           'RUN_STATES', 'END_STATES', 'RUN_STATUS', 'CUSTOM_PREFIX', 'STORAGES',
           'RECORDING_SIDECAR', 'TRIM_SOURCES']

#: How the plant node steps: ``realtime`` (1/dt of wall time), ``lockstep`` (each step waits
#: for the controller's command), ``freerun`` (as fast as possible, no controller).
MODES = ('realtime', 'lockstep', 'freerun')

#: Region switching: at the start of each step (``step``, as the seed) or at the crossing
#: located inside the step (``event``).
SWITCHING_MODES = ('step', 'event')

#: The arithmetic of a step: ``numpy`` (the reference,
#: :class:`~aeroservo_sim.engine.switched.SwitchedSystem`), ``compiled`` (the numba kernel of
#: :mod:`aeroservo_sim.engine.kernels`), ``auto``
#: (compiled where numba is importable and the scheme is ``switch``, else numpy).
BACKENDS = ('auto', 'numpy', 'compiled')

#: How :func:`aeroservo_sim.engine.kernels.run_many` spreads a batch of cases.
BATCH_BACKENDS = ('threads', 'processes', 'serial')

#: Lockstep QoS reliability of the per-step topics.
RELIABILITIES = ('reliable', 'best_effort')

#: The ``state`` of a plant status (``plant_status`` JSON, ``/diagnostics``):
#: ``running``, ``paused``; and the end states :data:`END_STATES`.
RUN_STATES = ('running', 'paused', 'finished', 'diverged', 'stopped', 'timeout')

#: Plant states after which the run is over: ``finished`` (reached its duration),
#: ``diverged`` (the divergence test of :mod:`aeroservo_sim.model.regions`), ``stopped`` (stepping
#: stopped for another reason), ``timeout`` (lockstep: the controller never answered).
END_STATES = ('finished', 'diverged', 'stopped', 'timeout')

#: The status of an offline run (:class:`~aeroservo_sim.engine.simulate.SimulationResult.status`).
RUN_STATUS = ('ok', 'diverged')

#: Prefix of this package's keys in a rosbag2 ``custom_data``.
CUSTOM_PREFIX = 'aeroservo_sim.'

#: The recorder's description of a bag (its custom_data, as JSON) beside the storage file,
#: for a recording that ended before it could write metadata.yaml.
RECORDING_SIDECAR = 'aeroservo_recording.json'

#: Bag storage plugins the recorder writes.
STORAGES = ('mcap', 'sqlite3')

#: The trimmed state a run starts from: ``computed`` at the run's airspeed, or the trim case's
#: stored vector (``deck``).
TRIM_SOURCES = ('computed', 'deck')
