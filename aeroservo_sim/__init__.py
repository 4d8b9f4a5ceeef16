"""aeroservo_sim: nonlinear aeroservoelastic simulation by the discrete state-space approach.

The numerical core (``model``, ``theodorsen``, ``rfa``, ``statespace``, ``flutter``,
``discretize``, ``database``, ``switched``, ``disturbances``, ``simulate``, ``analysis``)
imports no ROS; the ROS 2 nodes in ``aeroservo_sim.nodes`` are thin glue around it.

References
----------
P. C. Chen and E. Sulaeman, "Nonlinear Response of Aeroservoelastic Systems Using Discrete
State-Space Approach", AIAA Journal 41(9), 2003.
"""

import os as _os

# The matrices here are small (tens of states): BLAS threads only add contention, and a busy
# second core slowed the preface phase tenfold in measurements. Users can still override.
_os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

__version__ = '0.1.0'
