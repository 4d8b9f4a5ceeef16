"""The analysis inputs of a recorded run: the per-step series of a bag, aligned by step.

:func:`bag_series` picks the coordinates among the recorded sensors (the displacement sensors
named like the model's coordinates), takes the reference signal from the first nonlinear
parameter, the region from the ``region`` topic and the rates from the recorded state, each
aligned to the sensors by time stamp (sim time) or by sample (realtime mode).
"""
import numpy as np

from .reader import bag_error

__all__ = ['bag_series', 'aligned']


def aligned(base, other):
    """Indices (into base, into other) of the samples with equal stamps."""
    _, ib, io = np.intersect1d(base.stamps, other.stamps, assume_unique=False,
                               return_indices=True)
    return ib, io


def bag_series(bag):
    """The analysis inputs of a bag: time, coordinates, reference, region, rates.

    Returns
    -------
    dict
        ``t`` (N,) [s], ``names`` (coordinates), ``units`` {name: unit}, ``signals`` (N, m),
        ``ref`` (N,) and ``ref_name``, ``region`` (N,) or None, ``region_names``,
        ``rates`` {name: (N,)} (from the recorded state if any, else numerical derivatives),
        ``dt``, ``time_axis`` ('stamps' or 'samples'), ``commands`` (the controller's
        commands per sample: ``names``, ``units``, ``values``) and ``speeds`` (``[(t,
        speed)]``: the airspeed at the start and after each change). The signals are the
        sensors named like the model's coordinates (displacements), or every sensor where
        none is (loads and accelerations, as the strut-braced wing's).

    Raises
    ------
    InputError
        No sensor messages, or no coordinates among the sensors.
    """
    path = bag.path
    if 'sensors' not in bag.topics:
        raise bag_error(path, 'the bag has no sensors topic (/sensors); recorded topics: '
                               + ', '.join(sorted(bag.topics)))
    sensors = bag.topics['sensors']
    if len(sensors) < 4:
        raise bag_error(path, f'the bag has {len(sensors)} sensor message(s) on /sensors; '
                               'at least 4 are needed for an analysis')
    info = bag.plant_info
    if not info:
        raise bag_error(path, 'the bag has no plant_info (sensor kinds and the model\'s '
                               'coordinates are unknown)')
    kinds = {s['name']: s.get('kind') for s in info.get('sensors', [])}
    sensor_units = {s['name']: s.get('unit', '') for s in info.get('sensors', [])}
    labels = {s['name']: s['label'] for s in info.get('sensors', [])
              if s.get('label') and s['label'] != s['name']}
    coords = [c['name'] for c in info.get('coordinates', [])]
    units = {c['name']: c.get('unit', '') for c in info.get('coordinates', [])}
    names = [c for c in coords if c in sensors.channels and kinds.get(c) == 'displacement']
    if not names:        # sensors that are not coordinates (loads, accelerations): those
        names = list(sensors.channels)
    if not names:
        raise bag_error(path, f'the sensors have no channel names (model coordinates '
                               f'{coords})')
    units = {n: units.get(n) or sensor_units.get(n, '') for n in names}
    dt = float(info.get('dt') or 0) or None
    if bag.time_source == 'sim':
        t = sensors.t
        time_axis = 'stamps'
    else:   # realtime: wall-clock stamps jitter; the plant publishes once per step
        t = np.arange(len(sensors)) * (dt or float(np.median(np.diff(sensors.t))))
        time_axis = 'samples'
    if dt is None:
        dt = float(np.median(np.diff(t)))
    signals = np.column_stack([sensors.channel(n) for n in names])
    ref, ref_name = signals[:, 0], names[0]
    params = bag.topics.get('nonlinear_parameters')
    if params is not None and len(params) and params.values.shape[1]:
        if time_axis == 'stamps':
            ib, ip = aligned(sensors, params)
        else:
            ib = ip = np.arange(min(len(sensors), len(params)))
        if len(ib) >= 4:
            keep = ib
            t, signals = t[keep], signals[keep]
            ref = params.values[ip, 0]
            ref_name = params.channels[0] if params.channels else 'nonlinear parameter 0'
            sensors_idx = keep
        else:
            sensors_idx = np.arange(len(sensors))
    else:
        sensors_idx = np.arange(len(sensors))
    region = None
    reg = bag.topics.get('region')
    if reg is not None and len(reg):
        if time_axis == 'stamps':
            _, ir, ia = np.intersect1d(sensors.stamps[sensors_idx], reg.stamps,
                                       return_indices=True)
            if len(ir) == len(sensors_idx):
                region = reg.values[ia]
        elif len(reg) >= len(sensors_idx):
            region = reg.values[:len(sensors_idx)]
    rates = {}
    state = bag.topics.get('state')
    if state is not None and len(state) and time_axis == 'stamps':
        _, ir, ia = np.intersect1d(sensors.stamps[sensors_idx], state.stamps,
                                   return_indices=True)
        if len(ir) == len(sensors_idx):
            for n in names:
                if f'{n}_dot' in state.channels:
                    rates[n] = state.channel(f'{n}_dot')[ia]
    for i, n in enumerate(names):
        if n not in rates:
            rates[n] = np.gradient(signals[:, i], t)
    commands = _commands(bag, sensors, sensors_idx)
    speeds = _speed_history(bag, sensors, time_axis, dt)
    return {'t': t, 'names': names, 'units': units, 'signals': signals, 'ref': ref,
            'ref_name': ref_name, 'region': region,
            'region_names': list(info.get('regions', [])), 'rates': rates, 'dt': dt,
            'time_axis': time_axis, 'commands': commands, 'speeds': speeds,
            'labels': {n: labels[n] for n in names if n in labels}}


def _commands(bag, sensors, index):
    """The controller's commands aligned to the sensor samples ``index``: ``{'names',
    'units', 'values' (N, m)}``, NaN where a step has no recorded command.

    A command echoes the step tag of the sensors it answers, so it is matched to its step by
    tag (lockstep and realtime; the first of repeated answers); untagged commands (freerun,
    another controller) by their order.
    """
    inputs = (bag.plant_info or {}).get('inputs', [])
    names = [i['name'] for i in inputs]
    units = {i['name']: i.get('unit', '') for i in inputs}
    values = np.full((len(index), len(names)), np.nan)
    cmd = bag.topics.get('actuator_command')
    if cmd is None or not len(cmd) or cmd.values.ndim != 2 \
            or cmd.values.shape[1] != len(names):
        return {'names': names, 'units': units, 'values': values}
    steps = sensors.tags[index] if sensors.tags is not None else None
    if steps is not None and cmd.tags is not None and np.all(steps >= 0) \
            and np.any(cmd.tags >= 0):
        tagged = np.nonzero(cmd.tags >= 0)[0]
        _, ia, ib = np.intersect1d(steps, cmd.tags[tagged], return_indices=True)
        values[ia] = cmd.values[tagged[ib]]
    else:
        m = min(len(index), len(cmd))
        values[:m] = cmd.values[:m]
    return {'names': names, 'units': units, 'values': values}


def _speed_history(bag, sensors, time_axis, dt):
    """``[(t, speed)]``: the airspeed at the start and after each change, from the plant's
    latched description (published again when the airspeed changes), on the series' time
    axis (in realtime the sample whose stamp follows the change).
    """
    td = bag.topics.get('plant_info')
    run_id = (bag.plant_info or {}).get('run_id')
    out = []
    if td is not None:
        for stamp, v in zip(td.stamps, td.values):
            if not isinstance(v, dict) or v.get('speed') is None or \
                    (run_id and v.get('run_id') not in (run_id, None)):
                continue
            if time_axis == 'stamps':
                when = float(stamp) * 1e-9
            else:
                when = float(np.searchsorted(sensors.stamps, stamp)) * dt
            if not out or float(v['speed']) != out[-1][1]:
                out.append((max(when, 0.0) if out else 0.0, float(v['speed'])))
    return out
