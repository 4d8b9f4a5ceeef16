"""The analysis of a recorded run: the summary of ``aeroservo-sim simulate --json`` from a bag.

:func:`analyze_bag` computes the same summary as ``aeroservo-sim simulate --json`` from the
recorded sensors: the coordinates are the displacement sensors named like the model's
coordinates, the reference signal is the first nonlinear parameter, region switches come from
the ``region`` topic. :func:`analyze_bag_report` (what ``aeroservo-sim analyze`` runs) recovers
an unfinished recording first and draws the figure on request.
"""
import os

import numpy as np

from ..inputs.errors import InputError
from .align import bag_series
from .reader import read_bag
from .recovery import recover_bag

__all__ = ['analyze_bag', 'analyze_bag_report']


def analyze_bag(path, settle_time=None, bag=None):
    """Summary of a recorded run, with the keys of ``aeroservo-sim simulate --json``.

    Parameters
    ----------
    path : str or path-like
        The bag folder.
    settle_time : float, optional
        Start of the settled part [s] (default: the second half of the run).
    bag : BagData, optional
        An already read bag (then ``path`` is only used in messages).

    Returns
    -------
    dict
        ``regime``, ``rms`` (by coordinate name, in the coordinate's unit), ``frequency``
        [Hz], ``steps``, ``settle_time``, ``harmonic_fraction``, ``periodic_misfit``,
        ``region_switches``, ``status`` (as ``summary_from_arrays``), and ``speed``, ``dt``,
        ``switching``, ``events`` (None: not recorded), ``diverged_at``; plus ``bag``,
        ``model_hash``, ``reference``, ``messages`` (per topic), ``duplicates``,
        ``time_axis``.

    Raises
    ------
    InputError
        See :func:`read_bag`; also a bag without sensor messages or coordinates.
    """
    from ..analysis.response import summary_from_arrays
    bag = bag if bag is not None else read_bag(path)
    s = bag_series(bag)
    last = bag.status() or {}
    status = 'diverged' if last.get('state') == 'diverged' else 'ok'
    rp = bag.run_parameters
    speed = last.get('speed', rp.get('speed'))
    regions = _region_report(bag, s, speed)
    summary = summary_from_arrays(s['t'], s['signals'], s['names'], s['ref'], status,
                                  settle_time, s['region'],
                                  regions.pop('unstable_regions', ()))
    out = summary.as_dict()
    out.update(regions)
    out.update({
        'speed': None if speed is None else float(speed), 'dt': s['dt'],
        'switching': rp.get('switching', 'event'), 'events': None,
        'diverged_at': float(last['sim_time']) if status == 'diverged' else None,
        'bag': os.path.abspath(bag.path), 'model_hash': bag.model_hash,
        'reference': s['ref_name'], 'time_axis': s['time_axis'],
        'messages': {k.lstrip('/'): v for k, v in bag.message_counts.items()},
        'duplicates': {k: v.duplicates for k, v in bag.topics.items() if v.duplicates},
    })
    return out


def _region_report(bag, series, speed):
    """The region report of :func:`aeroservo_sim.analysis.response.region_report` for a bag,
    when its model file (plant_info) can be read; ``{}`` otherwise.
    """
    info = bag.plant_info or {}
    region = series.get('region')
    if region is None or not len(region) or speed is None or not info.get('model_file'):
        return {}
    from ..analysis.response import region_report
    from ..model.schema import load_model
    try:
        model = load_model(info['model_file'])
    except InputError:
        return {}
    if model.content_hash != info.get('model_hash'):
        return {}                        # the file has changed since: no claim about it
    return region_report(model, series['t'], np.asarray(region, int), float(speed))


def analyze_bag_report(path, settle_time=None, plot=None):
    """:func:`analyze_bag`, and with ``plot`` the figure of time histories, phase planes and
    spectra (:func:`aeroservo_sim.analysis.plots.bag_figure`). Returns ``(summary, plant_info)``.
    """
    recovered = None
    if os.path.isdir(path) and not os.path.isfile(os.path.join(path, 'metadata.yaml')):
        recovered = recover_bag(path)     # an unfinished recording (a SIGKILLed recorder)
    bag = read_bag(path)
    out = analyze_bag(path, settle_time, bag=bag)
    if recovered is not None:
        out['recovered'] = recovered
    info = bag.plant_info or {}
    if plot:
        from ..analysis.plots import bag_figure
        speed = f' at U = {out["speed"]:g} m/s' if out.get('speed') is not None else ''
        title = (f'{info.get("model", "recorded run")}{speed}: {out["regime"]}, '
                 f'{out["frequency"]:.2f} Hz  ({os.path.basename(os.path.abspath(path))}, '
                 f'{out["steps"]} steps, model {out.get("model_hash") or "?"})')
        bag_figure(bag_series(bag), out, plot, title)
    return out, info
