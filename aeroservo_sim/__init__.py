"""aeroservo_sim: nonlinear aeroservoelastic simulation by the discrete state-space approach.

The numerical core (``model``, ``theodorsen``, ``rfa``, ``statespace``, ``flutter``,
``discretize``, ``database``, ``switched``, ``disturbances``, ``simulate``, ``analysis``)
imports no ROS; the ROS 2 nodes in ``aeroservo_sim.nodes`` are thin glue around it.

References
----------
P. C. Chen and E. Sulaeman, "Nonlinear Response of Aeroservoelastic Systems Using Discrete
State-Space Approach", AIAA Journal 41(9), 2003.
"""

__version__ = '0.1.0'
