"""The run defaults: one set for the CLI, the nodes, the launch file and
``config/aeroservo_sim.yaml``.

What depends on the aircraft comes from its model file: the initial condition of a run (the
model's ``initial`` entry; at rest without one) and the airspeed (the model's ``flight.speed``).
Everything else is here. ``test_defaults`` checks that the shipped parameter file and the
node parameters agree with these values.
"""
import numpy as np

__all__ = ['DT', 'SWITCHING', 'BACKEND', 'MODE', 'RUN_DURATION', 'GUST_LENGTH', 'GUST_DELAY',
           'SETTLE', 'FLUTTER_SPEEDS']

#: Time step [s] of the discrete system (the seed's 1 ms).
DT = 1e-3

#: Region switching (:data:`aeroservo_sim.vocabulary.SWITCHING_MODES`).
SWITCHING = 'event'

#: Stepping arithmetic (:data:`aeroservo_sim.vocabulary.BACKENDS`).
BACKEND = 'auto'

#: The plant node's mode (:data:`aeroservo_sim.vocabulary.MODES`).
MODE = 'lockstep'

#: Sim time [s] of ``aeroservo-sim run`` and ``demo``.
RUN_DURATION = 10.0

#: Length [m] of a 1-cosine gust when none is given: 25 semichords of the Conner airfoil
#: (FAR 25.341's 12.5 chords).
GUST_LENGTH = 6.35

#: Sim time [s] at which a gust of ``run --gust`` starts.
GUST_DELAY = 1.0

#: Start of the settled part of a response for RMS and classification: None = the second half.
SETTLE = None

#: Airspeeds [m/s] of a flutter scan when neither the command (``flutter --speeds``) nor the
#: model (``flight.flutter_scan``) gives them: 1 to 60 m/s in steps of 0.25 m/s. Read-only
#: (shared by every scan).
FLUTTER_SPEEDS = np.arange(1.0, 60.0 + 1e-9, 0.25)
FLUTTER_SPEEDS.flags.writeable = False
