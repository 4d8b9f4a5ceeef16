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

__all__ = ['analyze_bag', 'analyze_bag_report', 'export_series', 'speed_text']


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
        ``time_axis``, ``recording`` (the steps recorded and missed per topic, ``complete``:
        :meth:`~aeroservo_sim.bags.reader.BagData.recording`).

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
        # the steps the recording missed per topic (complete: none missed)
        'recording': bag.recording(),
        # what a person reads for each signal (the model's output labels; ids elsewhere)
        'labels': s.get('labels') or {},
    })
    from ..analysis.response import command_summary
    controller = bag.controller
    c = s['commands']
    out['commands'] = command_summary(s['t'], c['values'], c['names'],
                                      summary.settle_time,
                                      (controller or {}).get('command_limit'), c['units'])
    out['speed_history'] = [{'t': t, 'speed': u} for t, u in s['speeds']]
    out['controller'] = controller
    out['disturbance_schedule'] = bag.disturbance_schedule
    return out


def speed_text(history, final=None):
    """``'U = 17.447 m/s'``, or with changes ``'U = 17.447 m/s, 10.3 m/s from 4.000 s'``
    (``history``: ``[{'t', 'speed'}]``; ``final``: the speed when there is no history).
    """
    if not history:
        return '' if final is None else f'U = {final:g} m/s'
    parts = [f'{history[0]["speed"]:g} m/s'] + [f'{h["speed"]:g} m/s from {h["t"]:.3f} s'
                                                 for h in history[1:]]
    return 'U = ' + ', '.join(parts)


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
        speed = speed_text(out['speed_history'], out.get('speed'))
        speed = f' at {speed}' if speed else ''
        title = (f'{info.get("model", "recorded run")}{speed}: {out["regime"]}, '
                 f'{out["frequency"]:.2f} Hz  ({os.path.basename(os.path.abspath(path))}, '
                 f'{out["steps"]} steps, model {out.get("model_hash") or "?"})')
        bag_figure(bag_series(bag), out, plot, title)
    return out, info


def export_series(bag, path, kind):
    """Write a bag's aligned time histories (:func:`~aeroservo_sim.bags.align.bag_series`)
    to ``path`` as ``kind``: {'.csv', '.npz', '.parquet'}; returns the column names.

    Columns: ``t``, the coordinates (``<name>``), their rates (``<name>_dot``), the reference
    (``v_<name>``), ``region``, and each command channel (``command_<name>``; NaN where a
    step has no recorded command), all in SI units.
    """
    s = bag_series(bag)
    cols = {'t': s['t']}
    for i, n in enumerate(s['names']):
        cols[n] = s['signals'][:, i]
    for n in s['names']:
        cols[f'{n}_dot'] = s['rates'][n]
    cols[f'v_{s["ref_name"]}'] = s['ref']
    if s['region'] is not None:
        cols['region'] = np.asarray(s['region'], float)
    for i, n in enumerate(s['commands']['names']):
        cols[f'command_{n}'] = s['commands']['values'][:, i]
    if kind == '.npz':
        with open(path, 'wb') as f:
            np.savez(f, **cols)
    elif kind == '.parquet':
        import pyarrow as pa
        import pyarrow.parquet as pq
        pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), path)
    else:
        np.savetxt(path, np.column_stack(list(cols.values())), delimiter=',',
                   header=','.join(cols), comments='')
    return list(cols)
