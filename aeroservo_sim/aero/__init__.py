"""Unsteady aerodynamics: generalized aerodynamic forces and their rational approximation.

Modules
-------
theodorsen
    Theodorsen's 2-D airfoil with a trailing-edge flap (exact C(k)), per unit span.
dlm
    Doublet-lattice boxes and AIC matrices on wing macroelements (via DLR's ``panelaero``),
    symmetric half models.
splines
    Structural grids -> aerodynamic points: beam spline (SPLINE2), rigid spline (SPLINE3).
gaf
    Q_hh(ik) and the gust column Q_hG(ik) from AICs and mode shapes.
rfa
    Roger's rational function approximation of tabulated forces.
verification
    A fit checked against forces it was not fitted to (a dense grid of k), and the fitting
    frequencies a tabulated list needs in its gaps.
"""
__all__ = ['theodorsen', 'dlm', 'splines', 'gaf', 'rfa', 'verification']
