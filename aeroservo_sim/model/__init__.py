"""The model: sub-linear systems indexed by nonlinear parameters, and their discrete database.

This package answers "where is the model assembled": the system as dataclasses (``system``),
the model file read and validated into them (``schema``), each sub-system's continuous state
space (``statespace``, Chen & Sulaeman eq. 2-4), its zero-order-hold discretization
(``discretize``, eq. 5) and the run-time database of the preface phase (``database``,
sec. III), with the grid of nonlinear parameters that says which region a state is in
(``regions``).

Modules
-------
system
    :class:`system.Model` and its parts (coordinates, regions, nonlinear parameters,
    aerodynamics, inputs, outputs): the nonlinear system as data.
schema
    The model file (YAML plus arrays) read and validated into a :class:`system.Model`.
overlay
    A nonlinearity overlay: regions added to an imported linear model by a small file that
    names it (grid displacements and springs through the imported mode shapes).
statespace
    The continuous state space of one region at one airspeed.
discretize
    Zero-order hold by one block matrix exponential.
database
    :class:`database.RuntimeDatabase`: every region's discrete matrices, per airspeed, on disk.
regions
    :class:`regions.RegionGrid`: region lookup, boundary crossing and divergence.

Entry point: :func:`schema.load_model`, then :class:`database.RuntimeDatabase`.
Imports no rclpy, nothing of the engine or the analysis.
"""
