"""Figures that read well: no text drawn over other text, and none cut off at the edge.

Each figure function of :mod:`aeroservo_sim.analysis.plots` and :mod:`aeroservo_sim.study.plots`
is rendered at its own default size from a short run of the shipped models (the Conner airfoil
and the strut-braced wing), then every visible text of the figure is measured in pixels after
a draw: the suptitle, axes titles, axis labels, tick labels (of the ticks in view), offset texts
(``1e7``), texts in the axes, colorbar labels and ticks, and each legend as one box. No two may
overlap, and each must lie inside the figure (the PNG is saved without ``bbox_inches``, so what
is outside is lost). Text over data (a legend on the curves) is not checked: look at the PNG.
"""
import os

import numpy as np
import pytest

from aeroservo_sim.testing import CONNER, SOURCE_ROOT as ROOT

SBW = os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml')
#: Pixels two boxes may share before they overlap (antialiased edges of adjacent glyphs).
TOLERANCE = 1.0


# -- the measurement ----------------------------------------------------------------------
def _ticks_in_view(axis):
    """The tick labels that are drawn: visible, non-empty, their tick inside the view."""
    lo, hi = sorted(axis.get_view_interval())
    span = (hi - lo) or 1.0
    out = []
    for tick in axis.get_major_ticks() + axis.get_minor_ticks():
        loc = tick.get_loc()
        if loc is None or not lo - 1e-9 * span <= loc <= hi + 1e-9 * span:
            continue
        for label in (tick.label1, tick.label2):
            if label.get_visible() and label.get_text().strip():
                out.append(label)
    return out


def text_boxes(fig):
    """``[(description, Bbox)]`` of every text ``fig`` draws, in display pixels.

    Walks the figure (suptitle, figure texts and legends) and each visible axes (its three
    titles, its texts, and where its axes are on: axis labels, offset texts, the tick labels in
    view), colorbars included. Legends count as one box each.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    if not hasattr(fig.canvas, 'get_renderer'):
        FigureCanvasAgg(fig)                  # a closed figure: draw it off screen again
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    # the Text objects themselves (their public getters give strings): private attributes
    texts = [('suptitle', fig._suptitle), ('supxlabel', fig._supxlabel),
             ('supylabel', fig._supylabel)] + [('figure text', t) for t in fig.texts]
    legends = [('figure legend', lg) for lg in fig.legends]
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        name = _axes_name(ax)
        texts += [(f'title of {name}', t) for t in (ax.title, ax._left_title, ax._right_title)]
        texts += [(f'text in {name}', t) for t in ax.texts]
        if ax.get_legend() is not None:
            legends.append((f'legend of {name}', ax.get_legend()))
        if not ax.axison:
            continue
        for xy, axis in (('x', ax.xaxis), ('y', ax.yaxis)):
            texts += [(f'{xy} label of {name}', axis.label),
                      (f'{xy} offset text of {name}', axis.offsetText)]
            texts += [(f'{xy} tick of {name}', t) for t in _ticks_in_view(axis)]
    seen = set()                               # the suptitle is also one of fig.texts
    texts = [(w, t) for w, t in texts if t is not None and not (id(t) in seen or seen.add(id(t)))]
    boxes = [(f'{what} {t.get_text()!r}', t.get_window_extent(renderer)) for what, t in texts
             if t.get_visible() and t.get_text().strip()]
    boxes += [(what, lg.get_window_extent(renderer)) for what, lg in legends
              if lg.get_visible()]
    return boxes


def _axes_name(ax):
    return f"axes {ax.get_title() or ax.get_ylabel() or ax.get_label()!r}"


def overlaps(fig, tolerance=TOLERANCE):
    """Every problem of ``fig``: pairs of overlapping texts and texts outside the figure."""
    boxes = text_boxes(fig)
    problems = []
    W, H = fig.bbox.width, fig.bbox.height
    for what, b in boxes:
        if b.x0 < -tolerance or b.y0 < -tolerance or b.x1 > W + tolerance or \
                b.y1 > H + tolerance:
            problems.append(f'{what} is outside the figure ({_fmt(b)} in {W:.0f}x{H:.0f})')
    xy = np.array([[b.x0, b.y0, b.x1, b.y1] for _, b in boxes]).reshape(-1, 4)
    for i in range(len(boxes)):
        j = np.arange(i + 1, len(boxes))
        w = np.minimum(xy[i, 2], xy[j, 2]) - np.maximum(xy[i, 0], xy[j, 0])
        h = np.minimum(xy[i, 3], xy[j, 3]) - np.maximum(xy[i, 1], xy[j, 1])
        for k in j[(w > tolerance) & (h > tolerance)]:
            problems.append(f'{boxes[i][0]} overlaps {boxes[k][0]} '
                            f'({_fmt(boxes[i][1])} and {_fmt(boxes[k][1])})')
    return problems


def _fmt(b):
    return f'[{b.x0:.0f}, {b.y0:.0f}, {b.x1:.0f}, {b.y1:.0f}] px'


def test_the_measurement_finds_overlaps_and_cut_off_text():
    """The check can fail: a suptitle on an axes title, tick labels run together and a text
    beyond the edge are found; the same axes laid out by the layout engine have none.
    """
    from aeroservo_sim.analysis.plots import _plt
    plt = _plt()

    def figure(layout):
        fig, ax = plt.subplots(figsize=(4, 3), layout=layout)
        ax.set_title('column header')
        ax.set_xlabel('airspeed U [m/s]')
        fig.suptitle('the figure title')
        return fig, ax

    fig, _ = figure('constrained')
    assert overlaps(fig) == []
    plt.close(fig)
    fig, ax = figure(None)
    fig.subplots_adjust(top=0.85)
    fig.suptitle('the figure title', y=0.88)     # as tight_layout left the demo's
    ax.set_xticks(np.linspace(0.0, 1.0, 40))
    ax.text(1.2, 0.5, 'beyond the right edge', transform=ax.transAxes)
    found = overlaps(fig)
    plt.close(fig)
    assert any(p.startswith("suptitle 'the figure title' overlaps title of axes 'column "
                            "header'") for p in found), found
    assert any(p.startswith('x tick') and 'overlaps x tick' in p for p in found), found
    assert "text in axes 'column header' 'beyond the right edge' is outside the figure" in \
        '\n'.join(found)


# -- the figures, each at its default size, from short runs of the shipped models --------
#: ``plots.save`` writes PNGs at this resolution; the texts are measured at it.
SAVE_DPI = 110


@pytest.fixture
def drawn(monkeypatch, tmp_path):
    """``drawn(make)``: run ``make(png)`` (a figure function writing ``png``), measure the
    figure as it is saved, and fail on any problem :func:`overlaps` finds.
    """
    from aeroservo_sim.analysis import plots
    real_save = plots.save
    seen = []

    def save(fig, path):
        fig.set_dpi(SAVE_DPI)
        seen.append(overlaps(fig))
        real_save(fig, path)

    monkeypatch.setattr(plots, 'save', save)   # the study figures import it when called

    def draw(make):
        png = str(tmp_path / f'figure_{len(seen)}.png')
        make(png)
        assert len(seen) == 1 and os.path.getsize(png) > 10000, 'no figure was saved'
        problems = seen.pop()
        assert not problems, 'texts that cannot be read:\n' + '\n'.join(problems)
    return draw


@pytest.fixture(scope='module')
def conner():
    from aeroservo_sim.model.schema import load_model
    return load_model(CONNER)


@pytest.fixture(scope='module')
def sbw():
    from aeroservo_sim.model.schema import load_model
    return load_model(SBW)


@pytest.fixture(scope='module')
def conner_run(conner):
    """1.5 s at 17.447 m/s after the seed's one-cycle flap oscillation (0.35 rad, 3 Hz)."""
    from aeroservo_sim.engine.simulate import one_cycle_flap, simulate
    return simulate(conner, 17.447, 1.5, 1e-3, disturbances=[one_cycle_flap(conner, 0.35, 3.0)])


@pytest.fixture(scope='module')
def sbw_run(sbw):
    """The demo's strut-braced wing case for 3 s: -1 g trim, the deck's gust dgust33 (the
    strut buckles at about 2.2 s), as ``simulate --trim=-1g --gust dgust33``.
    """
    from aeroservo_sim.analysis.trim import trimmed_simulation
    from aeroservo_sim.engine.disturbances import OneMinusCosineGust
    gust = next(g for g in sbw.gusts if g['name'] == 'dgust33')
    speed = sbw.speed                                   # flight.speed: 198.12 m/s
    return trimmed_simulation(sbw, speed, '-1g', 3.0, 1e-3, disturbances=[
        OneMinusCosineGust(gust['amplitude'], gust['length'], speed, gust['delay'])])


def _series(result, names, units, signals, rates):
    """What :func:`aeroservo_sim.bags.align.bag_series` returns for a recording of ``result``
    (sim-time stamps, one message a step).
    """
    return {'t': result.t, 'names': names, 'units': units, 'signals': signals,
            'rates': rates, 'ref': signals[:, 0], 'ref_name': names[0],
            'region': result.region, 'region_names': result.regions, 'dt': result.dt,
            'time_axis': 'stamps'}


def _bag_title(model, summary, speed, steps):
    """The title ``analyze --plot`` (and so ``make demo``) gives the bag figure."""
    return (f'{model.name} at U = {speed:g} m/s: {summary["regime"]}, '
            f'{summary["frequency"]:.2f} Hz  (bag_20261219-203330, {steps} steps, '
            f'model {model.content_hash[:16]})')


def test_bag_figure_of_the_sbw_demo(drawn, sbw, sbw_run):
    """``make demo CASE=sbw``: seven load and acceleration sensors (the figure whose title was
    drawn over its column headers).
    """
    from aeroservo_sim.analysis.plots import bag_figure
    from aeroservo_sim.analysis.response import summarize
    res = sbw_run
    names = [o.name for o in sbw.outputs]
    units = {o.name: o.unit for o in sbw.outputs}
    rates = {n: np.gradient(res.y[:, i], res.dt) for i, n in enumerate(names)}
    summary = summarize(res).as_dict()
    series = _series(res, names, units, res.y, rates)
    title = _bag_title(sbw, summary, res.speed, res.steps)
    drawn(lambda png: bag_figure(series, summary, png, title))


def test_bag_figure_of_the_conner_demo(drawn, conner, conner_run):
    from aeroservo_sim.analysis.plots import bag_figure
    from aeroservo_sim.analysis.response import summarize
    res = conner_run
    names = list(res.coordinates)
    units = {c.name: c.unit for c in conner.coordinates}
    signals = np.column_stack([res.coordinate(n) for n in names])
    rates = {n: res.coordinate(f'{n}_dot') for n in names}
    summary = summarize(res).as_dict()
    series = _series(res, names, units, signals, rates)
    title = _bag_title(conner, summary, res.speed, res.steps)
    drawn(lambda png: bag_figure(series, summary, png, title))


def test_flutter_figure(drawn, conner):
    from aeroservo_sim.analysis.flutter import flutter_analysis
    from aeroservo_sim.analysis.plots import flutter_figure
    results = flutter_analysis(conner, np.arange(1.0, 60.0, 0.5))
    drawn(lambda png: flutter_figure(results, png,
                                     title=f'{conner.name}: eigenvalues vs airspeed'))


def test_flutter_figure_of_four_regions(drawn, sbw):
    """The strut-braced wing's four regions, the longest legend. The eigenvalues are computed
    on 13 airspeeds of its scan; the flutter points are those of ``flutter`` on the full scan
    (its bisection takes tens of seconds).
    """
    from aeroservo_sim.analysis.flutter import FlutterResult, modal_table
    from aeroservo_sim.analysis.plots import flutter_figure
    points = {'nominal': (254.08, 3.940), 'strut_buckled': (175.70, 3.727),
              'wing_buckled': (105.15, 0.525), 'wing_and_strut_buckled': (175.70, 3.727)}
    speeds = np.asarray(sbw.flutter_scan)[::25]
    results = []
    for r, name in enumerate(sbw.region_names):
        f, z = modal_table(sbw, r, speeds)
        u, fu = points[name]
        results.append(FlutterResult(region=name, flutter_speed=u, flutter_frequency=fu,
                                     kind='flutter', speeds=speeds, frequency=f, damping=z,
                                     oscillatory_speed=u, oscillatory_frequency=fu))
    drawn(lambda png: flutter_figure(results, png,
                                     title=f'{sbw.name}: eigenvalues vs airspeed'))


def test_parameter_sweep_figure(drawn, conner):
    from aeroservo_sim.analysis.flutter import parameter_sweep
    from aeroservo_sim.analysis.plots import parameter_sweep_figure
    points = parameter_sweep(conner, 'K_beta', [0.5, 1.5, 3.0, 4.5], np.arange(1.0, 60.0, 1.0))
    drawn(lambda png: parameter_sweep_figure('K_beta', points, png))


@pytest.mark.parametrize('case', ['conner', 'sbw'])
def test_time_history_figure(drawn, case, conner, conner_run, sbw, sbw_run):
    """As ``simulate --plot``: every coordinate, then the region (the wing: 15 modes)."""
    from aeroservo_sim.analysis.plots import time_history_figure
    from aeroservo_sim.analysis.response import summarize
    model, res = (conner, conner_run) if case == 'conner' else (sbw, sbw_run)
    units = {c.name: c.unit for c in model.coordinates}
    series = [(n, units[n], res.coordinate(n)) for n in res.coordinates]
    title = f'{model.name} at U = {res.speed:g} m/s: {summarize(res).regime}'
    drawn(lambda png: time_history_figure(res.t, series, png, title=title,
                                          regions=(res.region, res.regions)))


def test_response_sweep_figure(drawn, conner):
    """As ``sweep --relative --plot``, five airspeeds of 1.5 s, with the experiment's points."""
    from aeroservo_sim.analysis.plots import response_sweep_figure
    from aeroservo_sim.analysis.response import summarize
    from aeroservo_sim.analysis.sweep import experiment_rms
    from aeroservo_sim.engine.simulate import one_cycle_flap, simulate
    u_f = 23.83
    rows = []
    for ratio in (0.2, 0.4, 0.6, 0.8, 1.05):
        res = simulate(conner, ratio * u_f, 1.5, 1e-3,
                       disturbances=[one_cycle_flap(conner, 0.35, 3.0)])
        rows.append(dict(summarize(res).as_dict(), speed=ratio * u_f))
    units = {c.name: c.unit for c in conner.coordinates}
    drawn(lambda png: response_sweep_figure(rows, png, u_f, experiment_rms(),
                                            conner.coordinate_names, units))


@pytest.mark.parametrize('open_loop', [None, 23.83])
def test_delay_sweep_figure(drawn, open_loop):
    from aeroservo_sim.analysis.closedloop import delay_sweep
    from aeroservo_sim.analysis.plots import delay_sweep_figure
    from aeroservo_sim.engine.controllers import load_controller
    from aeroservo_sim.model.schema import load_model
    from aeroservo_sim.testing import CONNER_ACTUATED
    model = load_model(CONNER_ACTUATED)
    ctrl = load_controller(os.path.join(ROOT, 'config', 'controllers',
                                        'flutter_suppression.yaml'),
                           len(model.outputs), len(model.inputs), 1e-3)
    rows = delay_sweep(model, 1e-3, ctrl, [0, 4, 8], np.arange(5.0, 60.0, 1.0))
    drawn(lambda png: delay_sweep_figure(rows, png, open_loop))


@pytest.fixture(scope='module')
def study():
    """The freeplay clearance study, small: 3 gaps x 6 airspeeds, 1 s each, run here."""
    pa = pytest.importorskip('pyarrow', reason='needs pyarrow: pip install .[study]')
    from aeroservo_sim.study import cases
    from aeroservo_sim.study.results import table_schema
    from aeroservo_sim.study.runner import StudyContext, run_cases
    from aeroservo_sim.study.spec import study_from_dict
    spec = study_from_dict({
        'name': 'freeplay_clearance', 'model': CONNER, 'duration': 1.0, 'seed': 1,
        'outputs': ['beta', 'hinge_moment'],
        'fixed': {'one_cycle.amplitude': 0.35, 'one_cycle.frequency': 3.0},
        'grid': {'delta0': {'start': 'radians(0.5)', 'stop': 'radians(3.0)', 'num': 3},
                 'speed_ratio': {'start': 0.3, 'stop': 1.05, 'num': 6}},
        'plot': {'kind': 'map', 'x': 'speed_ratio', 'y': 'delta0', 'amplitude': 'beta',
                 'units': {'delta0': 'rad'}}}, 'study.yaml')
    ctx = StudyContext(spec.model, spec.duration, spec.dt, spec.switching, spec.settle_time,
                       list(spec.outputs), spec.seed, dict(spec.controllers))
    rows = run_cases(ctx, list(cases.iter_cases(spec)))
    return spec, pa.Table.from_pylist(rows, schema=table_schema(spec))


@pytest.mark.parametrize('amplitude', ['beta', 'hinge_moment'])
def test_stability_map_figure(drawn, study, amplitude):
    from aeroservo_sim.study.plots import stability_map_figure
    spec, table = study
    drawn(lambda png: stability_map_figure(table, spec, png, 'speed_ratio', 'delta0',
                                           amplitude))


def test_stability_map_figure_with_every_regime(drawn, study):
    """All six regimes in the key (its widest), as a large study may have."""
    from aeroservo_sim.study.plots import SEVERITY, stability_map_figure
    spec, table = study
    regimes = (list(SEVERITY) + ['error']) * table.num_rows
    table = table.set_column(table.schema.get_field_index('regime'), 'regime',
                             [regimes[:table.num_rows]])
    drawn(lambda png: stability_map_figure(table, spec, png, 'speed_ratio', 'delta0',
                                           'beta'))


@pytest.mark.parametrize('outputs, by', [(['beta', 'hinge_moment'], 'delta0'),
                                         (['hinge_moment'], 'speed_ratio'),
                                         (['beta'], None)])
def test_exceedance_figure(drawn, study, outputs, by):
    """Three curves a panel; six (their key beside the panel); one of all cases."""
    from aeroservo_sim.study.plots import exceedance_figure
    spec, table = study
    drawn(lambda png: exceedance_figure(table, spec, png, outputs, by))


def test_time_history_figure_with_the_command_and_a_speed_change(drawn):
    """As ``simulate --plot`` with a controller (the actuated airfoil, the flutter-suppression
    law that saturates): the command, its spectrum, RMS values, a marked airspeed change.
    """
    from aeroservo_sim.analysis.plots import time_history_figure
    from aeroservo_sim.analysis.response import command_summary
    from aeroservo_sim.engine.controllers import load_controller
    from aeroservo_sim.engine.simulate import one_cycle_flap, simulate
    from aeroservo_sim.model.schema import load_model
    model = load_model(os.path.join(ROOT, 'config', 'models', 'conner_actuated.yaml'))
    law = load_controller(os.path.join(ROOT, 'config', 'controllers', 'flutter_suppression.yaml'),
                          4, 1, 1e-3)
    res = simulate(model, 28.0, 1.5, 1e-3, controller=law,
                   disturbances=[one_cycle_flap(model, 0.2, 3.0)])
    units = {c.name: c.unit for c in model.coordinates}
    series = [(n, units[n], res.coordinate(n)) for n in res.coordinates]
    commands = [('actuator_command', 'rad', res.command[:, 0])]
    summary = command_summary(res.t, res.command, ['actuator_command'], limit=law.command_limit,
                              units={'actuator_command': 'rad'})
    drawn(lambda png: time_history_figure(
        res.t, series, png, title='conner_actuated at U = 28 m/s, 25 m/s from 1.000 s',
        regions=(res.region, res.regions), commands=commands, command_summary=summary,
        changes=[(1.0, 'U = 25 m/s')]))


def test_bag_figure_with_commands_and_a_speed_change(drawn, conner, conner_run):
    from aeroservo_sim.analysis.plots import bag_figure
    from aeroservo_sim.analysis.response import command_summary, summarize
    res = conner_run
    names = list(res.coordinates)
    units = {c.name: c.unit for c in conner.coordinates}
    signals = np.column_stack([res.coordinate(n) for n in names])
    rates = {n: res.coordinate(f'{n}_dot') for n in names}
    summary = summarize(res).as_dict()
    series = _series(res, names, units, signals, rates)
    u = 0.01 * np.sin(2 * np.pi * 11.3 * res.t)[:, None]
    series['commands'] = {'names': ['flap_moment'], 'units': {'flap_moment': 'N m'},
                          'values': u}
    series['speeds'] = [(0.0, 17.447), (0.8, 10.3)]
    summary['commands'] = command_summary(res.t, u, ['flap_moment'], limit=0.01,
                                          units={'flap_moment': 'N m'})
    title = _bag_title(conner, summary, res.speed, res.steps)
    drawn(lambda png: bag_figure(series, summary, png, title))
