"""Readers of other codes' files, turning them into this project's model files (no rclpy).

Modules
-------
bulk
    Bulk-data syntax shared by Nastran and ZAERO: small, large and free fields,
    continuations, Nastran numbers (``1.26+05``).
nastran
    ASCII OP4 matrices and the f06 tables of a modal analysis (bulk-data echo, eigenvalues,
    eigenvectors).
free_format
    ZAERO's free-format modal file (``ASSIGN FEM=...,FORM=FREE``): grids, frequencies,
    generalized masses and mode shapes.
zaero
    The cards of a ZAERO deck (CAERO7, SPLINE1/2/3, ATTACH, PANLST1/2/3, MKAEROZ, FIXMDEN,
    DGUST, NLFLTR, MLDTRIM, DMI/DMIL, ...), in the deck's units.
build
    The assembly: structure, doublet-lattice GAFs, sub-systems, nonlinear parameters, trim,
    gust and outputs, converted to SI in one place (:class:`build.Units`), written as a
    model YAML with its arrays in one ``.npz``.
sol145
    Nastran SOL 145 decks solved here: executive and case control, the stick or beam
    structure (assembled and its modes solved by :mod:`aeroservo_sim.structure`), the
    doublet-lattice Q_hh, the PK flutter cases, the FLUTTER SUMMARY, a model file.
pictures
    The picture of an import (``<name>_import.png``): grids, boxes and the first modes
    through the splines, structure and aerodynamics side by side.
command
    The ``aeroservo-sim import-zaero`` verb.

Why not pyNastran: it reads OP4 and (most) ZAERO cards, but pins numpy < 2, which the rest of
the project (numba, ROS 2 wheels) cannot use; the subset needed here is small, so it is read
by these modules and tested on the vendored deck.
"""
__all__ = ['bulk', 'nastran', 'free_format', 'zaero', 'build', 'sol145', 'pictures',
           'command']
