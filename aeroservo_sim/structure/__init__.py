"""Finite-element structure of stick and beam models: stiffness and mass assembled, modes solved.

Beside :mod:`aeroservo_sim.aero` in the layers (it imports only :mod:`aeroservo_sim.inputs`):
plain data in, matrices and modes out, no deck cards (:mod:`aeroservo_sim.importers.sol145`
turns a Nastran deck into these objects).

Modules
-------
fem
    Grids, bars and beams (with offsets), rods, scalar springs and masses, concentrated masses,
    rigid elements eliminated, single-point constraints; :func:`fem.assemble` and
    :func:`fem.modes` (the real eigenproblem, unit modal mass as Nastran's ``NORM=MASS``).
"""
__all__ = ['fem']
