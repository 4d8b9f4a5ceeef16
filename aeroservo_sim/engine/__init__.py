"""Time integration: one step of the switched system, the simulator around it, and its inputs.

This package answers "where is one step computed": :meth:`switched.SwitchedSystem.step` is
the definition (numpy), ``kernels`` its compiled twin (whole runs in one numba call, tested
against the definition), and :class:`simulate.Simulator` chooses between them and owns
initial conditions, disturbances and the control law's place in the loop.

Modules
-------
switched
    The switched (piecewise-linear) discrete system, one step at a time.
kernels
    Compiled stepping of whole runs and batches (numba; numpy where it is absent).
simulate
    Offline simulation (:func:`simulate.simulate`) and the stepper the plant node drives.
controllers
    Control laws (gain, state space, LQG, user classes) and the check of their commands.
disturbances
    Discrete gusts, Dryden / von Karman turbulence and pilot inputs.
schedule
    Run-time changes at sim times (airspeed steps and ramps, pauses), by step.

Entry point: :func:`simulate.simulate`. Imports no rclpy and nothing of the analysis.
"""
