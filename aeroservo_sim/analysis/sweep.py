"""Airspeed sweeps of the nonlinear response (the seed's Fig. 7), spread over the cores."""
import csv
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from .response import summarize
from ..model.database import RuntimeDatabase
from ..engine.simulate import one_cycle_flap, simulate

__all__ = ['response_sweep', 'experiment_rms', 'EXPERIMENT_CSV']

EXPERIMENT_CSV = os.path.join(os.path.dirname(os.path.dirname(__file__)), 'data',
                              'conner1997_experiment_rms.csv')


def _one_case(args):
    model, speed, duration, dt, amplitude, frequency, switching, initial, controller = args
    dist = [one_cycle_flap(model, amplitude, frequency)] if amplitude else []
    db = RuntimeDatabase(model, dt, speeds=[speed])
    ctrl = None
    if controller is not None:
        from ..engine.controllers import Channels, load_controller
        ctrl = load_controller(controller, len(model.outputs), len(model.inputs), dt,
                               Channels.from_model(model))
    result = simulate(model, speed, duration, dt, initial=initial, switching=switching,
                      disturbances=dist, database=db, controller=ctrl)
    row = summarize(result).as_dict()
    row['speed'] = float(speed)
    return row


def response_sweep(model, speeds, duration=30.0, dt=1e-3, one_cycle=0.35, frequency=3.0,
                   switching='event', initial=None, processes=None, progress=None,
                   controller=None):
    """Simulate at each airspeed and summarize (regime, RMS, frequency).

    Parameters
    ----------
    model : Model
    speeds : array_like
        Airspeeds [m/s].
    duration, dt : float
        Simulated time and step [s].
    one_cycle : float
        Amplitude [rad] of the one-cycle flap oscillation that starts each run (0: none).
    frequency : float
        Its frequency [Hz].
    switching : {'event', 'step'}
    initial : dict, optional
        Initial coordinates by name.
    processes : int, optional
        Worker processes (default: all cores).
    progress : callable, optional
        ``progress(done, total)`` after each case.
    controller : str, optional
        A controller spec (``zero``, a controller file, ``module:Class``): closed-loop runs.

    Returns
    -------
    list of dict
        One summary per speed, in the order given, with key ``speed`` added.
    """
    speeds = [float(u) for u in speeds]
    from ..engine import kernels
    if kernels.HAVE_NUMBA and model.scheme == 'switch' and controller is None:
        return _compiled_sweep(model, speeds, duration, dt, one_cycle, frequency, switching,
                               initial, processes, progress)
    jobs = [(model, u, duration, dt, one_cycle, frequency, switching, initial, controller)
            for u in speeds]
    processes = processes or os.cpu_count() or 1
    rows = []
    if processes == 1 or len(jobs) == 1:
        for i, job in enumerate(jobs):
            rows.append(_one_case(job))
            if progress:
                progress(i + 1, len(jobs))
        return rows
    with ProcessPoolExecutor(max_workers=processes) as pool:
        for i, row in enumerate(pool.map(_one_case, jobs)):
            rows.append(row)
            if progress:
                progress(i + 1, len(jobs))
    return rows


def _compiled_sweep(model, speeds, duration, dt, one_cycle, frequency, switching, initial,
                    processes, progress):
    """All cases in one parallel compiled kernel (numba threads over the cases)."""
    from ..engine import kernels
    from ..engine.simulate import initial_state, input_rows, result_from_run
    db = RuntimeDatabase(model, dt, speeds=[])
    subs = [db.get(u) for u in speeds]
    dist = [one_cycle_flap(model, one_cycle, frequency)] if one_cycle else []
    nsteps = int(round(duration / dt))
    U = input_rows(model, dist, subs[0], nsteps, dt, extra=1)
    W = input_rows(model, dist, subs[0], nsteps, dt, extra=1, where='instant')
    x0 = initial_state(model, subs[0].states, initial)
    rows = []
    # in chunks, so that the progress bar moves; each chunk uses every core
    chunk = max(2 * (processes or os.cpu_count() or 1), 8)
    for start in range(0, len(subs), chunk):
        part = subs[start:start + chunk]
        outs = kernels.run_many(part, x0, U[:nsteps], switching, model.limits, model.n,
                                workers=processes)
        for sub, speed, out in zip(part, speeds[start:start + chunk], outs):
            res = result_from_run(model, sub, U, out, switching, speed, dt, W)
            row = summarize(res).as_dict()
            row['speed'] = float(speed)
            rows.append(row)
        if progress:
            progress(len(rows), len(subs))
    return rows


def experiment_rms(path=EXPERIMENT_CSV):
    """Digitized wind-tunnel RMS amplitudes (Conner et al. 1997).

    Returns
    -------
    dict
        ``{dof: (u_over_uf array, rms array, unit)}`` with h in cm and angles in degrees.
    """
    out = {}
    with open(path, newline='') as f:
        rows = [line for line in f if not line.startswith('#')]
    for row in csv.DictReader(rows):
        dof = row['dof']
        xs, ys, unit = out.get(dof, ([], [], row['unit']))
        xs.append(float(row['u_over_uf']))
        ys.append(float(row['rms']))
        out[dof] = (xs, ys, unit)
    return {k: (np.array(x), np.array(y), u) for k, (x, y, u) in out.items()}
