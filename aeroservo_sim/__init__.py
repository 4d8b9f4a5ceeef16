"""aeroservo_sim: nonlinear aeroservoelastic simulation by the discrete state-space approach.

The packages, bottom up (``test/test_layout.py`` enforces the order):

``inputs``
    reading what a user gives, bounded, with errors that name the file and field;
``aero``
    unsteady aerodynamics: Theodorsen, doublet lattice, splines, rational approximations;
``model``
    the model file, each region's state space, its discretization and the run-time database;
``engine``
    one step of the switched system, its compiled twin, the simulator, laws and disturbances;
``analysis``
    flutter, closed loop, trim, the response's regime, sweeps and figures;
``importers`` and ``study``
    other codes' decks turned into models; thousands of cases on Dask;
``runtime``, ``bags``, ``nodes``, ``graph``
    the ROS side: protocol logic without ROS, the bags read back, the rclpy nodes, the
    node graph as processes;
``cli``
    the ``aeroservo-sim`` verbs.

``vocabulary`` (the named choices) and ``defaults`` (the run defaults) are shared by all.
Everything below ``runtime`` imports no ROS; the nodes are thin glue around it.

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
