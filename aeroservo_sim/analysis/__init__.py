"""What is learned from a model or a run: flutter, closed-loop stability, trim, sweeps, plots.

Modules
-------
flutter
    Linear flutter of each region (eigenvalues of the state matrix over airspeed).
closedloop
    The digital closed loop: plant sub-system, controller and delay.
trim
    Static aeroelastic trim at a load factor (the seed's P_0).
response
    RMS, dominant frequency and the type of motion of a response; the region report.
sweep
    Airspeed sweeps of the nonlinear response (the seed's Fig. 7) on all cores.
reference
    An independent reference integrator (scipy ``solve_ivp`` with events at boundaries).
plots
    Figures a person reads: labelled axes, SI units, degrees for angles.

Entry points: :func:`flutter.flutter_analysis`, :func:`response.summarize`.
Imports no rclpy.
"""
