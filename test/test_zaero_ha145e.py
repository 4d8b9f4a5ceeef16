"""ZAERO's flutter example HA145E (``test/data/zaero_ha145e``, provenance in its README): a
15-degree swept-back plate wing at M 0.45 with a surface spline, an f06 that prints 37
eigenvalues but the eigenvectors of four modes, non-unit modal masses and no NLFLTR.

References (written by the deck's own tools):
* ``ha145e.f06``, REAL EIGENVALUES (CYCLES): 34.34399, 210.0004, 260.4287, 634.7608 Hz;
  generalized masses 2.485460E-05, 9.088139E-06, 8.523230E-06, 7.943937E-06 (lbf s^2 in).
* ``ha145e.out``, "FLUTTER SPEED (IN/SEC) / FREQUENCY (HERTZ) AS A FUNCTION OF THE ASSUMED
  STRUCTURAL DAMPING" (K-method, ZONA6), G = 0.0 %: 5764.1 in/s at 110.126 Hz (mode 2).

The project's doublet lattice (subsonic, compressible kernel) on the same 24 boxes gives
147.43 m/s = 5804 in/s (+0.7 %) at 114.7 Hz (+4.2 %); both within 5 % as the issue asks, and
pinned here to 0.5 % so that a change shows; on 12 x 8 boxes 151.5 m/s (+3.5 %) at 109.5 Hz
(-0.6 %).
"""
import os
import re
import shutil

import numpy as np
import pytest

from aeroservo_sim.analysis.flutter import flutter_analysis
from aeroservo_sim.analysis.pk import pk_flutter
from aeroservo_sim.cli import main
from aeroservo_sim.importers.build import SLINCH, import_zaero, write_model
from aeroservo_sim.importers.nastran import read_f06
from aeroservo_sim.model.schema import load_model

DATA = os.path.join(os.path.dirname(__file__), 'data', 'zaero_ha145e')
DECK = os.path.join(DATA, 'ha145e.inp')
IN = 0.0254                                     # m
F06_HZ = [34.34399, 210.0004, 260.4287, 634.7608]
F06_GM = [2.485460e-05, 9.088139e-06, 8.523230e-06, 7.943937e-06]
ZAERO_K_SPEED = 5764.1 * IN                     # m/s (ha145e.out, g = 0)
ZAERO_K_FREQ = 110.126                          # Hz


@pytest.fixture(scope='module')
def imported(tmp_path_factory):
    result = import_zaero(DECK)
    folder = tmp_path_factory.mktemp('ha145e')
    path = write_model(result, str(folder), 'ha145e.yaml')
    return result, load_model(path), path


def test_the_reference_figures_are_the_files_own():
    # the flutter table of ha145e.out holds the K-method figures quoted above
    text = open(os.path.join(DATA, 'ha145e.out')).read()
    table = text[text.index('AS A FUNCTION OF THE ASSUMED STRUCTURAL DAMPING'):]
    speed, freq = re.search(r'\n\s+2\s+([\d.]+)/.*\n\s+([\d.]+)', table).groups()
    assert (float(speed), float(freq)) == (5764.1, 110.126)


def test_f06_modes_are_those_with_eigenvectors():
    m = read_f06(os.path.join(DATA, 'ha145e.f06'))
    assert m.modes == [1, 2, 3, 4]                  # of 37 in the eigenvalue table
    np.testing.assert_allclose(m.frequencies_hz, F06_HZ, rtol=2e-6)
    np.testing.assert_array_equal(m.generalized_mass, F06_GM)
    assert len(m.grids) == 40 and m.shapes.shape == (240, 4)
    assert m.shapes[6 * 39 + 2, 0] == 1.0           # grid 40 T3 of mode 1 (MAX normalization)


def test_import_is_linear_with_the_decks_masses(imported):
    result, model, _ = imported
    r = result.report
    assert r['n_modes'] == 4 and r['n_boxes'] == 24 and r['mach'] == 0.45
    assert r['units'] == 'SLIN/IN'
    np.testing.assert_allclose(r['frequencies_hz'], F06_HZ, rtol=2e-6)
    # generalized mass in SI: slinch in^2 = 175.127 kg x 0.0254^2 m^2
    M = model.regions[0].M
    np.testing.assert_allclose(np.diag(M), np.array(F06_GM) * SLINCH * IN ** 2, rtol=1e-12)
    assert SLINCH == pytest.approx(175.1268, rel=1e-6)
    w = np.sqrt(np.diag(model.regions[0].K) / np.diag(M)) / (2 * np.pi)
    np.testing.assert_allclose(w, F06_HZ, rtol=2e-6)
    assert [x.name for x in model.regions] == ['linear'] and not model.nonlinear_parameters
    assert r['regions'] == {'linear': "the modes' own stiffness (no NLFLTR)"}
    assert result.model['flight']['density'] == pytest.approx(1.0726e-7 * SLINCH / IN ** 3,
                                                              rel=1e-12)
    assert result.timings['total_s'] < 60


def test_flutter_within_5_percent_of_zaero(imported):
    _, model, _ = imported
    res = flutter_analysis(model, np.linspace(100.0, 200.0, 201))[0]
    assert res.kind == 'flutter'
    assert res.flutter_speed == pytest.approx(ZAERO_K_SPEED, rel=0.05)
    assert res.flutter_frequency == pytest.approx(ZAERO_K_FREQ, rel=0.05)
    # the project's own figures (pinned to see a change): +0.7 %, +4.2 %
    assert res.flutter_speed == pytest.approx(147.43, rel=5e-3)
    assert res.flutter_frequency == pytest.approx(114.75, rel=5e-3)


def test_pk_on_the_tables_agrees(imported):
    _, model, _ = imported
    pk = pk_flutter(model, 'linear', np.arange(60.0, 200.0, 2.0))
    assert pk.flutter_speed == pytest.approx(ZAERO_K_SPEED, rel=0.05)
    assert pk.flutter_frequency == pytest.approx(ZAERO_K_FREQ, rel=0.05)
    assert pk.flutter_speed == pytest.approx(147.42, rel=5e-3)


def test_the_mach_number_is_used(tmp_path, imported):
    # the same deck at M = 0: the incompressible kernel moves the flutter frequency by ~10 %
    _, model, _ = imported
    for name in ('ha145e.inp', 'ha145e.f06'):
        shutil.copy(os.path.join(DATA, name), tmp_path / name)
    text = (tmp_path / 'ha145e.inp').read_text()
    (tmp_path / 'ha145e.inp').write_text(text.replace('MKAEROZ 80      .45 ',
                                                      'MKAEROZ 80      0.0 '))
    r0 = import_zaero(str(tmp_path / 'ha145e.inp'))
    assert r0.report['mach'] == 0.0
    m0 = load_model(write_model(r0, str(tmp_path / 'm0'), 'm0.yaml'))
    speeds = np.linspace(100.0, 200.0, 201)
    f45 = flutter_analysis(model, speeds)[0].flutter_frequency
    f0 = flutter_analysis(m0, speeds)[0].flutter_frequency
    assert f0 / f45 - 1 > 0.05


def test_cli_import_and_flutter(tmp_path, capsys):
    out = tmp_path / 'model'
    assert main(['import-zaero', DECK, '-o', str(out)]) == 0
    assert 'wrote' in capsys.readouterr().out
    assert main(['flutter', '--model', str(out / 'ha145e.yaml'), '--speeds', '100:200:101',
                 '--json']) == 0
    import json
    (region,) = json.loads(capsys.readouterr().out)['regions']
    assert region['name'] == 'linear' and region['kind'] == 'flutter'
    assert region['flutter_speed'] == pytest.approx(147.43, rel=5e-3)
    assert region['pk']['agrees']


def test_simulate_takes_the_one_region_model(imported):
    # below the flutter speed a disturbance of mode 1 decays, above it grows until the
    # divergence bound (the limits: a quarter of REFB at some grid)
    from aeroservo_sim.engine.simulate import simulate
    _, model, _ = imported
    below = simulate(model, 130.0, 0.3, dt=1e-4, initial={'mode1': 1e-3})
    above = simulate(model, 160.0, 0.3, dt=1e-4, initial={'mode1': 1e-3})
    assert below.status == 'ok' and above.status == 'diverged'
    assert set(below.region.tolist()) == {0}


def test_the_plant_nodes_core_takes_the_one_region_model(imported, tmp_path):
    # what the ROS plant node runs (runtime.plant.PlantCore), without ROS: the same steps as
    # the offline run
    from aeroservo_sim.engine.simulate import simulate
    from aeroservo_sim.runtime.parameters import PLANT, PlantConfig
    from aeroservo_sim.runtime.plant import PlantCore
    _, model, path = imported
    v = {s.name: s.default for s in PLANT}
    v.update(model=path, database=str(tmp_path / 'db.npz'), duration=0.05, dt=1e-4,
             speed=140.0, initial=['mode1=0.001'])
    core = PlantCore(PlantConfig.from_values(v))
    assert core.sim.x[0] == 1e-3
    while core.advance():
        pass
    assert core.finished and core.sim.k == 500
    offline = simulate(model, 140.0, 0.05, 1e-4, initial={'mode1': 1e-3})
    np.testing.assert_allclose(core.sim.x, offline.x[-1], rtol=1e-12, atol=1e-18)
    assert np.max(np.abs(core.sim.x)) > 0


def test_a_finer_lattice_stays_within_5_percent(tmp_path):
    # the deck's 6 x 4 boxes are coarse for a doublet lattice: on 12 x 8 the flutter speed
    # rises to 151.5 m/s (+3.5 % against ZAERO's ZONA6 on the deck's boxes) and the frequency
    # falls to 109.5 Hz (-0.6 %); on 18 x 12 (not run here, 27 s) 152.8 m/s, 108.0 Hz
    shutil.copy(os.path.join(DATA, 'ha145e.f06'), tmp_path / 'ha145e.f06')
    text = open(DECK).read()
    for old, new in (('CAERO7  101     WING    0       7       5 ',
                      'CAERO7  101     WING    0       13      9 '),
                     ('PANLST2 101     101     101     THRU    124',
                      'PANLST2 101     101     101     THRU    196')):
        assert old in text
        text = text.replace(old, new)
    (tmp_path / 'ha145e.inp').write_text(text)
    r = import_zaero(str(tmp_path / 'ha145e.inp'))
    assert r.report['n_boxes'] == 96
    m = load_model(write_model(r, str(tmp_path / 'fine'), 'fine.yaml'))
    res = flutter_analysis(m, np.linspace(100.0, 200.0, 201))[0]
    assert res.flutter_speed == pytest.approx(ZAERO_K_SPEED, rel=0.05)
    assert res.flutter_frequency == pytest.approx(ZAERO_K_FREQ, rel=0.05)
    assert res.flutter_speed == pytest.approx(151.52, rel=5e-3)
    assert res.flutter_frequency == pytest.approx(109.47, rel=5e-3)
