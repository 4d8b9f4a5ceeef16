"""A nonlinearity on an imported linear model (issue 23, item 5): the overlay of
``examples/nastran_bah_nonlinear/`` on the BAH wing that ``import-nastran`` writes.

The overlay mounts the free-free BAH wing at its root grid 1 (a plunge spring k_plunge on T3)
with a bilinear pitch spring on R2: k_stiff within |root pitch| < alpha0, k_soft beyond, the
moment continuous. What is pinned, and where it comes from:

* the modal terms: ``K_r = K + k_plunge h h^T + k_r w w^T`` with ``h``, ``w`` the rows of the
  imported grid mode shapes (``mode_shapes``), the offset ``k_soft s0 w``; the moment of the
  two regions equal at the breakpoint (continuity);
* the frequencies of each region: the eigenvalues of its aeroelastic state matrix at 20 m/s
  (the root-pitch mode, 11.27 Hz stiff, 5.82 Hz soft); a run that stays in the band oscillates
  at the stiff one (zero crossings);
* a run beyond the band: the region at every sample is the cell of the sampled root pitch,
  and the period is the one of a one-degree-of-freedom bilinear oscillator with the two
  regions' frequencies and the run's amplitude (closed form below), between the two linear
  frequencies;
* the ROS graph, lockstep: the recorded /region and /nonlinear_parameters are the offline
  run's, bit for bit; realtime: the same first switch to a step.
"""
import json
import os
import shutil

import numpy as np
import pytest

from aeroservo_sim.inputs.errors import ModelError
from aeroservo_sim.testing import SOURCE_ROOT

EXAMPLE = os.path.join(SOURCE_ROOT, 'examples', 'nastran_bah_nonlinear',
                       'root_pitch_bilinear.yaml')
DECK = os.path.join(SOURCE_ROOT, 'examples', 'nastran_bah', 'bah_plane_qhh.bdf')


@pytest.fixture(scope='module')
def layout(tmp_path_factory):
    """The example's layout in a temporary folder: the imported base in
    ``nastran_bah/model/``, the overlay (unchanged) in ``nastran_bah_nonlinear/``.
    """
    from aeroservo_sim.importers import sol145
    root = tmp_path_factory.mktemp('overlay')
    result = sol145.solve(DECK)
    base = sol145.write_model(result, str(root / 'nastran_bah' / 'model'), 'bah_plane_qhh.yaml')
    (root / 'nastran_bah_nonlinear').mkdir()
    overlay = root / 'nastran_bah_nonlinear' / 'root_pitch_bilinear.yaml'
    shutil.copy(EXAMPLE, overlay)
    return {'root': root, 'base': base, 'overlay': str(overlay), 'result': result}


@pytest.fixture(scope='module')
def model(layout):
    from aeroservo_sim.model.schema import load_model
    return load_model(layout['overlay'])


def _pitch_mode(model, region):
    """The eigenvalue of the region's state matrix whose mode has the most root pitch."""
    from aeroservo_sim.model.statespace import aeroelastic_system
    w = model.nonlinear_parameters[0].coefficients
    ev, vec = np.linalg.eig(aeroelastic_system(model, model.speed, region).A)
    osc = [j for j in range(ev.size) if ev[j].imag > 0.5]
    j = max(osc, key=lambda j: abs(w @ vec[:model.n, j]) / np.linalg.norm(vec[:model.n, j]))
    return ev[j]


def _period(t, v, t_end):
    """Mean period from the zero crossings of ``v`` before ``t_end`` (interpolated)."""
    i = np.nonzero((np.sign(v[:-1]) != np.sign(v[1:])) & (t[1:] <= t_end))[0]
    tz = t[i] - v[i] * (t[i + 1] - t[i]) / (v[i + 1] - v[i])
    return 2 * np.mean(np.diff(tz))


def test_the_imported_model_carries_the_grid_mode_shapes(layout):
    from aeroservo_sim.model.schema import load_model
    base = load_model(layout['base'])
    r = layout['result']
    assert base.mode_shapes.grids == list(range(1, 21))            # the deck's 20 grids
    keep = [int(c.name[4:]) - 1 for c in base.coordinates]         # mode5 left out
    np.testing.assert_array_equal(base.mode_shapes.phi, r.modes.shapes[:, keep])
    # grid 1 R2 (component 5) is row 6 * 0 + 4; the names and numbers agree
    np.testing.assert_array_equal(base.mode_shapes.row(1, 'R2'), r.modes.shapes[4, keep])
    np.testing.assert_array_equal(base.mode_shapes.row(6, 3), r.modes.shapes[32, keep])


def test_the_overlay_is_an_ordinary_three_region_model(layout, model):
    from aeroservo_sim.model.schema import load_model
    base = load_model(layout['base'])
    p = model.parameters
    h, w = base.mode_shapes.row(1, 'T3'), base.mode_shapes.row(1, 'R2')
    assert model.region_names == ['pitch_soft_below', 'pitch_stiff', 'pitch_soft_above']
    assert model.region_names[model.nominal_region] == 'pitch_stiff'
    assert model.nonlinear_parameters[0].name == 'root_pitch'
    np.testing.assert_array_equal(model.nonlinear_parameters[0].coefficients, w)
    np.testing.assert_allclose(model.nonlinear_parameters[0].breakpoints,
                               [-np.radians(0.1), np.radians(0.1)], rtol=1e-15)
    K0 = base.regions[0].K + p['k_plunge'] * np.outer(h, h)
    scale = np.abs(model.regions[1].K).max()
    for reg, k in zip(model.regions, (p['k_soft'], p['k_stiff'], p['k_soft'])):
        np.testing.assert_allclose(reg.K, K0 + k * np.outer(w, w), rtol=0, atol=1e-12 * scale)
    a0, s0 = p['alpha0'], p['alpha0'] * (1 - p['k_stiff'] / p['k_soft'])
    np.testing.assert_allclose(model.regions[2].offset_force, p['k_soft'] * s0 * w, rtol=1e-12)
    np.testing.assert_allclose(model.regions[0].offset_force, -p['k_soft'] * s0 * w, rtol=1e-12)
    assert not np.any(model.regions[1].offset_force)
    # the moment is continuous: the elastic forces of neighbouring regions agree where the
    # root pitch is on their breakpoint (any state there: w . q = +-alpha0)
    rng = np.random.default_rng(0)
    for sign, (i, j) in ((1, (1, 2)), (-1, (1, 0))):
        q = rng.normal(size=model.n)
        q += (sign * a0 - w @ q) * w / (w @ w)
        fi = model.regions[i].K @ q - model.regions[i].offset_force
        fj = model.regions[j].K @ q - model.regions[j].offset_force
        np.testing.assert_allclose(fi, fj, rtol=0, atol=1e-9 * np.abs(fi).max())
    # the outputs: the base's coordinates, then the overlay's grid displacements
    assert [o.name for o in model.outputs][-2:] == ['root_pitch', 'tip_heave']
    np.testing.assert_array_equal(model.outputs[-1].coefficients, base.mode_shapes.row(6, 'T3'))
    # a parameter changed by name reads the overlay again (studies, sweeps)
    soft = model.with_parameters(k_soft=5e8)
    np.testing.assert_allclose(soft.regions[2].K - model.regions[2].K, 2.5e8 * np.outer(w, w),
                               rtol=0, atol=1e-12 * scale)
    assert soft.content_hash != model.content_hash


def test_the_modal_springs_are_the_deck_with_its_springs(layout, model):
    """The independent check of ``Phi^T dK Phi``: the deck re-solved here with the mount as
    CELAS springs to the ground (grid 1 T3 and R2) has the region's vacuum frequencies (the
    projection on the 7 imported modes is a Rayleigh-Ritz model: measured 0.05 % on the
    root-pitch mode, 0.8 % at worst, 16.49 against 16.36 Hz). The deck's in-plane mode (8.70
    Hz), left out by the import, is no coordinate.
    """
    from aeroservo_sim.importers import sol145
    from aeroservo_sim.structure import fem
    deck = layout['result'].deck
    p = model.parameters
    for region, k in ((1, p['k_stiff']), (2, p['k_soft'])):
        s = sol145.structure_of(deck, deck.subcases[0].spc)
        s.springs += [fem.Spring(9001, p['k_plunge'], (1, 3)), fem.Spring(9002, k, (1, 5))]
        full = fem.modes(fem.assemble(s), 12).frequency
        full = full[np.abs(full - 8.703) > 0.01]
        R = model.regions[region]
        modal = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(R.M, R.K)).real)) / (2 * np.pi)
        np.testing.assert_allclose(modal, full[:modal.size], rtol=0.01)
        pitch = _pitch_mode(model, region).imag / (2 * np.pi)      # with the aerodynamics
        j = np.argmin(np.abs(modal - pitch))
        assert modal[j] == pytest.approx(full[j], rel=1e-3)


def test_each_region_has_its_own_root_pitch_frequency(model):
    """The linear model of each region at 20 m/s: the root-pitch mode at 11.16 Hz (stiff)
    and 5.80 Hz (soft), both stable (damping 0.22 % and 0.49 %). The p-k on the base's tables
    (no fit) gives 11.252 and 5.809 Hz: at 20 m/s the 11 Hz mode sits at k = 7, beyond the
    base's Roger fit (k <= 0.5, where its flutter and rigid-body modes are), -0.9 % there.
    """
    stiff, soft = _pitch_mode(model, 1), _pitch_mode(model, 2)
    assert _pitch_mode(model, 0) == pytest.approx(soft, rel=1e-9)
    assert stiff.imag / (2 * np.pi) == pytest.approx(11.156, abs=0.01)
    assert soft.imag / (2 * np.pi) == pytest.approx(5.795, abs=0.01)
    from aeroservo_sim.model.statespace import aeroelastic_system
    for i in range(3):
        assert np.linalg.eigvals(aeroelastic_system(model, model.speed, i).A).real.max() < 0


def test_a_run_within_the_band_oscillates_at_the_stiff_frequency(model):
    from aeroservo_sim.engine.simulate import simulate
    r = simulate(model, model.speed, 2.0, initial={'mode2': 0.2})     # root pitch 0.24 alpha0
    assert set(r.region.tolist()) == {1}
    f = 1 / _period(r.t, r.v[:, 0], 2.0)
    assert f == pytest.approx(_pitch_mode(model, 1).imag / (2 * np.pi), rel=3e-3)


def test_a_run_beyond_the_band_switches_on_the_breakpoints_and_softens(model):
    from aeroservo_sim.engine.simulate import simulate
    from aeroservo_sim.model.regions import RegionGrid
    r = simulate(model, model.speed, 2.0, initial=model.initial)      # mode2 = 8
    v = r.v[:, 0]
    a0 = model.parameters['alpha0']
    assert v[0] / a0 == pytest.approx(9.52, abs=0.01)
    assert set(r.region.tolist()) == {0, 1, 2}
    # the region of every sample is the cell of its root pitch: a switch is a crossing
    grid = RegionGrid.of(model)
    cells = np.array([grid.index([x]) for x in v])
    np.testing.assert_array_equal(r.region, cells)
    first = int(np.nonzero(r.region != r.region[0])[0][0])
    assert v[first - 1] > a0 >= v[first]
    # the period of a 1-DOF bilinear oscillator (stiffness ratio k1/k2 = w1^2/w2^2) of the
    # run's amplitude A: outside, harmonic at w2 about s0 = d (1 - k1/k2); inside, at w1
    w1, w2 = _pitch_mode(model, 1).imag, _pitch_mode(model, 2).imag
    d, k = a0, (w1 / w2) ** 2
    t_end = 0.6
    peaks = [abs(v[i]) for i in range(1, int(t_end / r.dt))
             if abs(v[i]) >= abs(v[i - 1]) and abs(v[i]) >= abs(v[i + 1]) and abs(v[i]) > d]
    A = np.mean(peaks)
    s0 = d * (1 - k)
    outside = np.arccos((d - s0) / (A - s0)) / w2
    speed_d = w2 * np.sqrt((A - s0) ** 2 - (d - s0) ** 2)
    inside = np.arcsin(d / np.hypot(d, speed_d / w1)) / w1
    period = 4 * (outside + inside)
    measured = _period(r.t, v, t_end)
    assert measured == pytest.approx(period, rel=0.03)
    f = 1 / measured
    assert w2 / (2 * np.pi) < f < w1 / (2 * np.pi)
    assert f == pytest.approx(6.9, abs=0.15)


def _broken(layout, tmp_path, edit, base_edit=None):
    """A copy of the layout with the overlay (and the base) edited; the overlay's path."""
    root = tmp_path / 'l'
    shutil.copytree(layout['root'], root)
    ov = root / 'nastran_bah_nonlinear' / 'root_pitch_bilinear.yaml'
    ov.write_text(edit(ov.read_text()))
    if base_edit:
        b = root / 'nastran_bah' / 'model' / 'bah_plane_qhh.yaml'
        b.write_text(base_edit(b.read_text()))
    return str(ov)


@pytest.mark.parametrize('edit,base_edit,field,words', [
    (lambda t: t.replace('{grid: 6, component: T3}', '{grid: 99, component: T3}'), None,
     'outputs[1].displacements[0].grid', 'grid 99 is not in the mode shapes'),
    (lambda t: t.replace('{grid: 1, component: R2, coefficient', '{grid: 1, component: R7, '
                         'coefficient'), None,
     'nonlinear_parameters[0].displacements[0].component', "expected 1 to 6 or one of"),
    (lambda t: t.replace('base: ../nastran_bah/model/', 'base: ../nowhere/'), None, 'base',
     'no model file'),
    (lambda t: t, lambda t: t.split('mode_shapes:')[0],
     'nonlinear_parameters[0].displacements', 'has no mode_shapes'),
    (lambda t: t.replace('{parameter: root_pitch, stiffness: k_stiff}',
                         '{parameter: tip, stiffness: k_stiff}'), None,
     'regions[1].springs[0].parameter', "'tip' is not a nonlinear parameter"),
    (lambda t: t.replace('cell: [2]', 'cell: [3]'), None, 'regions[2].cell',
     'expected 1 cell indices'),
    (lambda t: t.replace('k_soft: 2.5e8 ', 'k_soft: 2.5e8x '), None, 'parameters.k_soft', ''),
])
def test_a_bad_overlay_names_the_file_and_the_field(layout, tmp_path, edit, base_edit, field,
                                                    words):
    from aeroservo_sim.model.schema import load_model
    path = _broken(layout, tmp_path, edit, base_edit)
    with pytest.raises(ModelError) as err:
        load_model(path)
    assert err.value.source == path and err.value.field == field, str(err.value)
    assert words in str(err.value)


def test_the_cli_refuses_a_bad_overlay_in_one_line(layout, tmp_path, capsys):
    from aeroservo_sim.cli import main
    path = _broken(layout, tmp_path, lambda t: t.replace('{grid: 6, component: T3}',
                                                         '{grid: 99, component: T3}'))
    code = main(['simulate', '--model', path, '--duration', '0.1'])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert path in err[0] and 'outputs[1].displacements[0].grid' in err[0]


# --- the ROS graph ---------------------------------------------------------------------

@pytest.mark.ros
def test_lockstep_run_records_the_offline_switching(layout, model, tmp_path):
    pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
    from aeroservo_sim.bags.reader import read_bag
    from aeroservo_sim.engine.simulate import simulate
    from aeroservo_sim.testing.processes import run_cli
    bag = tmp_path / 'ls.bag'
    p = run_cli(tmp_path, 'run', '--mode', 'lockstep', '--model', layout['overlay'],
                '--duration', '1', '--record', str(bag), '--json', timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    status = json.loads(p.stdout)['status']
    assert status['steps'] == 1000 and status['speed'] == 20.0
    offline = simulate(model, model.speed, 1.0, initial=model.initial)
    assert status['region'] == model.region_names[offline.region[-1]]
    b = read_bag(bag)
    np.testing.assert_array_equal(np.asarray(b['region'].values).ravel(), offline.region)
    assert b['nonlinear_parameters'].channels == ['root_pitch']
    # the parameter is a combination of all modal coordinates: the plant takes it as one
    # product per step (Cv @ x), the offline run as one product of all steps (X @ Cv.T), and
    # BLAS may sum the two in another order (seen: 1 ulp at one step of 1001); the states
    # and so the regions are the same bit for bit
    np.testing.assert_allclose(np.asarray(b['nonlinear_parameters'].values)[:, 0],
                               offline.v[:, 0], rtol=1e-14, atol=1e-18)
    assert set(np.asarray(b['region'].values).tolist()) == {0, 1, 2}


@pytest.mark.ros
def test_realtime_run_switches_as_offline(layout, model, tmp_path):
    pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
    from aeroservo_sim.bags.reader import read_bag
    from aeroservo_sim.engine.simulate import simulate
    from aeroservo_sim.testing.processes import run_cli
    bag = tmp_path / 'rt.bag'
    p = run_cli(tmp_path, 'run', '--mode', 'realtime', '--model', layout['overlay'],
                '--duration', '1', '--record', str(bag), '--json', timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    status = json.loads(p.stdout)['status']
    assert status['steps'] == 1000
    offline = simulate(model, model.speed, 1.0, initial=model.initial)
    assert status['region'] == model.region_names[offline.region[-1]]
    assert set(np.asarray(read_bag(bag)['region'].values).ravel().tolist()) == {0, 1, 2}
    # the run's report: the first switch at the offline one's, to a step (realtime stamps
    # follow the samples), the final region the offline one's
    a = run_cli(tmp_path, 'analyze', str(bag), '--json', timeout=600)
    assert a.returncode == 0, a.stderr
    out = json.loads(a.stdout)
    first = float(offline.t[np.nonzero(offline.region != offline.region[0])[0][0]])
    assert out['first_switch_time'] == pytest.approx(first, abs=2e-3)
    assert out['final_region'] == status['region']
