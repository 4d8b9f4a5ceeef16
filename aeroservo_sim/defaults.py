"""The run defaults: one set for the CLI, the nodes, the launch file and
``config/aeroservo_sim.yaml``.

What depends on the aircraft comes from its model file: the initial condition of a run (the
model's ``initial`` entry; at rest without one) and the airspeed (the model's ``flight.speed``).
Everything else is here. ``test_defaults`` checks that the shipped parameter file and the
node parameters agree with these values.
"""
import os

import numpy as np

__all__ = ['default_model', 'DT', 'SWITCHING', 'BACKEND', 'MODE', 'RUN_DURATION',
           'GUST_LENGTH', 'GUST_DELAY', 'SETTLE', 'FLUTTER_SPEEDS']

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


def default_model():
    """The shipped Conner model file (``config/models/conner_freeplay.yaml``), found from any
    working directory: the installed share folder of a ROS 2 install, else the source tree.

    The one default model of every verb (``simulate``, ``flutter``, ``sweep``, ``run``) and of
    the plant node's empty ``model`` parameter.
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        share = get_package_share_directory('aeroservo_sim')
        path = os.path.join(share, 'config', 'models', 'conner_freeplay.yaml')
        if os.path.exists(path):
            return path
    except Exception:  # noqa: BLE001 - no ament index outside a ROS 2 install
        pass
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return os.path.join(here, 'config', 'models', 'conner_freeplay.yaml')
