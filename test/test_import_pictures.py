"""The picture of an import (grids, boxes, modes through the splines) and the outputs'
labels (what a person reads) from the model file through simulate, the bag figure and
plant_info.
"""
import json
import os
from types import SimpleNamespace

import numpy as np
import pytest

from aeroservo_sim.importers import pictures

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BAH = os.path.join(ROOT, 'examples', 'nastran_bah', 'bah_plane_qhh.bdf')
HA145E = os.path.join(ROOT, 'test', 'data', 'zaero_ha145e', 'ha145e.inp')
SBW_MODEL = os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml')


def _counts(fig):
    """Per axes (in order): the number of boxes and of grids it draws (the artists with gid
    ``boxes`` and ``grids``, counted after a draw: the projected polygons and points).
    """
    fig.canvas.draw()
    out = []
    for ax in fig.axes:
        boxes = sum(len(c.get_paths()) for c in ax.collections if c.get_gid() == 'boxes')
        grids = sum(len(c.get_offsets()) for c in ax.collections if c.get_gid() == 'grids')
        if boxes or grids:
            out.append((boxes, grids))
    return out


def _overlaps(fig):
    from test_figures import SAVE_DPI, overlaps
    fig.set_dpi(SAVE_DPI)
    return overlaps(fig)


def _plate(nx=3, ny=4):
    """A flat rectangular plate: grids on a grid, boxes between them, two modes (a bending
    and a twist) that the 'splines' carry exactly (box corners at the grid points).
    """
    x, y = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 2, ny), indexing='ij')
    grids = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    boxes = []
    for i in range(nx - 1):
        for j in range(ny - 1):
            a = lambda ii, jj: grids[ii * ny + jj]           # noqa: E731
            boxes.append([a(i, j), a(i + 1, j), a(i + 1, j + 1), a(i, j + 1)])
    boxes = np.array(boxes)
    shapes = [lambda p: p[..., 1] ** 2, lambda p: p[..., 1] * (p[..., 0] - 0.5)]
    gm = np.zeros((2, len(grids), 3))
    bm = np.zeros((2, len(boxes), 4, 3))
    for m, w in enumerate(shapes):
        gm[m, :, 2] = w(grids)
        bm[m, :, :, 2] = w(boxes)
    lines = [(i, i + 1) for i in range(len(grids) - 1) if (i + 1) % ny]
    return pictures.ImportGeometry('a test plate', list(range(1, len(grids) + 1)), grids,
                                   lines, boxes, [1, 2], [10.0, 20.0], gm, bm, [])


def test_the_picture_draws_every_box_and_grid_in_each_panel():
    g = _plate()
    fig = pictures.draw_import(g)
    counts = _counts(fig)
    # the model (3-D), then per mode the structure (grids) and the aerodynamics (boxes)
    assert counts == [(6, 12), (0, 12), (6, 0), (0, 12), (6, 0)], counts
    # the undeformed grids are drawn as lines in the mode panels, the deformed as points
    titles = [ax.get_title() for ax in fig.axes]
    assert any(t.startswith('mode 2 (20.000 Hz): structure') for t in titles), titles
    assert _overlaps(fig) == []


def test_the_picture_shows_what_the_splines_lose():
    """A spline that leaves the boxes still (a lost mode) reads as 0 on the aero side."""
    g = _plate()
    g.box_motion[1] = 0.0
    fig = pictures.draw_import(g)
    titles = [ax.get_title() for ax in fig.axes]
    assert 'mode 2: through the splines, on the boxes (largest vertical translation 0.00)' \
        in titles, titles


@pytest.fixture(scope='module')
def bah_light():
    """The BAH deck's structure, modes and boxes (no aerodynamic matrices: fast)."""
    from aeroservo_sim.aero.splines import GridSet
    from aeroservo_sim.importers import sol145
    deck = sol145.read_deck(BAH)
    s, a, m = sol145.structural_modes(deck, deck.subcases[0])
    systems, grids, _ = sol145.coordinate_systems(deck)
    gs = GridSet(a.ids, [grids[g] for g in a.ids],
                 [g.axes for g in sorted(s.grids, key=lambda g: g.id)])
    return SimpleNamespace(deck=deck, structure=s, assembly=a, modes=m, grid_set=gs,
                           aero=sol145.aero_model(deck, systems))


def test_the_bah_picture(bah_light, tmp_path):
    g = pictures.geometry_of_sol145(bah_light)
    # 20 grids, the wing and tail boxes, 2 rigid-body modes skipped
    assert len(g.grid_ids) == 20 and g.boxes.shape == (228, 4, 3)
    assert g.rigid == [1, 2] and g.modes == [3, 4, 5, 6]
    # the beams and the rigid bars (RBE2 to the mass grids, RBAR along the fuselage) drawn
    assert len(g.lines) == 5 + 10 + 4
    # the first bending mode through the splines moves the wing tip boxes up as the tip grid
    tip_grid = int(np.argmax(g.grids[:, 1]))
    tip_box = int(np.argmax(g.boxes[:, :, 1].mean(axis=1)))
    assert np.sign(g.grid_motion[0, tip_grid, 2]) == np.sign(g.box_motion[0, tip_box, 0, 2])
    fig = pictures.draw_import(g)
    assert _counts(fig) == [(228, 20)] + [(0, 20), (228, 0)] * 4
    assert _overlaps(fig) == []
    path = pictures.import_picture(g, str(tmp_path / 'bah_import.png'))
    assert os.path.getsize(path) > 100_000


@pytest.mark.process
def test_import_nastran_writes_the_picture(tmp_path):
    import subprocess
    import sys
    out = tmp_path / 'bah'
    p = subprocess.run([sys.executable, '-m', 'aeroservo_sim.cli', 'import-nastran', BAH,
                        '-o', str(out), '--json'], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    png = report['files']['picture']
    assert png == str(out / 'bah_plane_qhh_import.png') and os.path.getsize(png) > 100_000
    assert report['timings']['total'] < 60.0


def test_import_zaero_writes_the_picture(tmp_path, capsys):
    """HA145E (a plate, a surface spline): the picture beside the model file."""
    from aeroservo_sim.cli import main
    from aeroservo_sim.importers.build import import_zaero
    assert main(['import-zaero', HA145E, '-o', str(tmp_path), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['picture'] == str(tmp_path / 'ha145e_import.png')
    assert os.path.getsize(report['picture']) > 100_000
    assert report['timings']['total_s'] < 60.0
    g = pictures.geometry_of_zaero(import_zaero(HA145E))
    assert len(g.grid_ids) == 40 and g.boxes.shape == (24, 4, 3)
    assert len(g.lines) > 40                               # the CQUAD4 edges
    # positions in metres (the deck is in inches): the 5.5 in semispan
    assert g.grids[:, 1].max() == pytest.approx(5.52 * 0.0254, rel=0.02)
    # the surface spline interpolates the grids: the boxes move as the plate does
    assert np.abs(g.box_motion[0]).max() == pytest.approx(np.abs(g.grid_motion[0]).max(),
                                                          rel=0.25)
    main(['import-zaero', HA145E, '-o', str(tmp_path / 'none'), '--no-picture'])
    assert not os.path.exists(tmp_path / 'none' / 'ha145e_import.png')


# -- labels -----------------------------------------------------------------------------

SBW_LABELS = {
    'forcet1_1': 'wing axial force (grid 1)',
    'forcet1_8001': 'strut axial force (grid 8001)',
    'gridgt3_63': 'wing tip vertical acceleration (grid 63)',
    'gridgt3_43': 'wing-strut junction vertical acceleration (grid 43)',
    'gridxt1_8035': 'strut axial displacement (grid 8035)',
    'gridxt1_8041': 'strut axial displacement (grid 8041)',
    'strut_elongation': 'strut elongation (grid 8041 - grid 8035)',
}


@pytest.fixture(scope='module')
def sbw():
    from aeroservo_sim.model.schema import load_model
    return load_model(SBW_MODEL)


def test_the_shipped_sbw_outputs_have_labels(sbw):
    assert {o.name: o.label for o in sbw.outputs} == SBW_LABELS
    o = next(o for o in sbw.outputs if o.name == 'gridgt3_63')
    assert o.title == 'wing tip vertical acceleration (grid 63) [m/s^2]'


def test_a_label_is_optional_and_a_string(tmp_path):
    from aeroservo_sim.inputs.errors import InputError
    from aeroservo_sim.model.schema import load_model
    import yaml
    conner = os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml')
    raw = yaml.safe_load(open(conner))
    coords = [c['name'] for c in raw['coordinates']]
    raw['outputs'] = [{'name': 'tip', 'unit': 'm', 'coefficients': {coords[0]: 1.0},
                       'label': 'plunge of the elastic axis'},
                      {'name': 'pitch', 'unit': 'rad', 'coefficients': {coords[1]: 1.0}}]
    path = tmp_path / 'labelled.yaml'
    path.write_text(yaml.safe_dump(raw))
    m = load_model(str(path))
    assert [o.label for o in m.outputs] == ['plunge of the elastic axis', 'pitch']
    raw['outputs'][1]['label'] = 3
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(InputError, match=r'outputs\[1\]\.label'):
        load_model(str(path))


def test_the_generic_label_rule():
    """A deck other than the SBW: the component, tip/root, the direction, the quantity."""
    from aeroservo_sim.aero.splines import GridSet
    from aeroservo_sim.importers.build import output_label
    grids = GridSet([1, 2, 3], [[0, 0, 0], [0, 1, 0], [0, 2, 0]], [np.eye(3)] * 3)
    deck = SimpleNamespace(macroelements=[SimpleNamespace(label='WING')],
                           splines=[SimpleNamespace(grids=[1, 2, 3], labels=['WING'])])
    assert output_label(deck, grids, 'GRIDGT3', 3) == 'WING tip vertical acceleration (grid 3)'
    assert output_label(deck, grids, 'FORCET1', 1) == 'WING root fore-aft force (grid 1)'
    assert output_label(deck, grids, 'GRIDXR2', 2) == 'WING rotation about y (grid 2)'


def test_simulate_reports_and_plots_the_labels(sbw, monkeypatch, tmp_path, capsys):
    from aeroservo_sim.analysis import plots
    from aeroservo_sim.cli import main
    seen, problems = [], []
    real = plots.save

    def save(fig, path):
        seen.append([ax.get_ylabel() for ax in fig.axes])
        problems.extend(_overlaps(fig))
        real(fig, path)
    monkeypatch.setattr(plots, 'save', save)
    png = tmp_path / 'sbw.png'
    assert main(['simulate', '--model', SBW_MODEL, '--duration', '0.2', '--gust', '15:246:0',
                 '--json', '--plot', str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {n: o['label'] for n, o in out['outputs'].items()} == SBW_LABELS
    assert out['outputs']['gridgt3_63']['unit'] == 'm/s^2'
    assert out['outputs']['gridgt3_63']['peak'] > 0
    ylabels = ' '.join(seen[0]).replace('\n', ' ')
    assert 'wing tip vertical acceleration (grid 63) [m/s^2]' in ylabels, seen
    assert 'gridgt3_63' not in ylabels
    assert not problems, '\n'.join(problems)
    assert png.stat().st_size > 10_000
    # the text summary by label too
    assert main(['simulate', '--model', SBW_MODEL, '--duration', '0.1']) == 0
    assert 'RMS wing axial force (grid 1): ' in capsys.readouterr().out


def test_the_bag_figure_uses_the_labels(sbw, monkeypatch, tmp_path):
    """The demo's figure of the SBW: each output by its label, and the long labels fit."""
    from aeroservo_sim.analysis import plots
    seen, problems = [], []

    def save(fig, path):
        seen.append([ax.get_ylabel() for ax in fig.axes] + [ax.get_xlabel() for ax in fig.axes])
        problems.extend(_overlaps(fig))
    monkeypatch.setattr(plots, 'save', save)
    t = np.linspace(0, 4, 801)
    names = list(SBW_LABELS)
    units = {o.name: o.unit for o in sbw.outputs}
    scale = {'N': 1e7, 'm/s^2': 1e3, 'm': 1.0}
    sig = np.column_stack([scale[units[n]] * np.sin((5 + i) * t) * np.exp(t)
                           for i, n in enumerate(names)])
    series = {'t': t, 'names': names, 'units': units, 'signals': sig,
              'rates': {n: np.gradient(sig[:, i], t) for i, n in enumerate(names)},
              'ref': sig[:, 0], 'ref_name': names[0], 'region': None, 'dt': 0.005,
              'labels': SBW_LABELS, 'commands': {}, 'speeds': []}
    plots.bag_figure(series, {'settle_time': 2.0, 'frequency': 3.2}, str(tmp_path / 'b.png'),
                     'strutwing at U = 198.12 m/s')
    text = ' '.join(seen[0]).replace('\n', ' ')
    assert 'wing axial force (grid 1) [N]' in text and 'forcet1_1 [' not in text, seen
    assert 'wing-strut junction vertical acceleration (grid 43) [m/s^2]' in text
    assert not problems, '\n'.join(problems)


def test_plant_info_carries_the_labels(tmp_path):
    """The latched plant_info (what analyze, the recorder and a controller read): each sensor
    with its label; the sensor topics' channel names stay the machine ids.
    """
    from aeroservo_sim.runtime.parameters import PLANT, PlantConfig
    from aeroservo_sim.runtime.plant import PlantCore
    values = {p.name: p.default for p in PLANT}
    values.update(model=SBW_MODEL, database=str(tmp_path / 'db.npz'))
    info = PlantCore(PlantConfig.from_values(values)).info()
    assert {s['name']: s['label'] for s in info['sensors']} == SBW_LABELS
