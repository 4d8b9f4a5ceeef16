"""The command line: JSON shapes, plots, and exit status 2 with a clear message on bad input."""
import json
import os

import numpy as np
import pytest

from aeroservo_sim.testing import CONNER, SOURCE_ROOT as ROOT, cli


@pytest.mark.process
def test_flutter_json_and_plot(tmp_path):
    png = tmp_path / 'flutter.png'
    p = cli('flutter', '--model', CONNER, '--json', '--plot', str(png))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    names = [r['name'] for r in out['regions']]
    assert names == ['flap_below', 'freeplay', 'flap_above']
    nominal = out['regions'][2]
    assert nominal['flutter_speed'] == pytest.approx(23.9, rel=0.03)
    assert nominal['flutter_frequency'] > 0
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.process
def test_flutter_parameter_sweep_json(tmp_path):
    p = cli('flutter', '--model', CONNER, '--sweep', 'K_beta=1.0:1.6:4', '--json',
            '--plot', str(tmp_path / 'k.png'))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out['parameter'] == 'K_beta'
    assert [pt['value'] for pt in out['points']] == pytest.approx([1.0, 1.2, 1.4, 1.6])
    assert set(out['points'][0]) == {'value', 'flutter_speed', 'flutter_frequency'}


@pytest.mark.process
def test_simulate_json_keys_out_file_and_plot(tmp_path):
    csv = tmp_path / 'run.csv'
    p = cli('simulate', '--model', CONNER, '--speed', '17.447', '--duration', '4',
            '--initial', 'alpha=0.01', '--json', '--out', str(csv),
            '--plot', str(tmp_path / 'run.png'))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert {'regime', 'rms', 'frequency', 'steps'} <= set(out)
    assert set(out['rms']) == {'h', 'alpha', 'beta'}
    assert out['steps'] == 4000
    data = np.genfromtxt(csv, delimiter=',', names=True)
    assert len(data) == 4001
    assert data['alpha'][0] == pytest.approx(0.01)


@pytest.mark.process
def test_simulate_text_says_the_regions_growth_is_its_linear_systems():
    # the LCO at 20 m/s ends in the freeplay region, whose linear system is unstable at that
    # speed; the switching bounds it, so the text must not call the run unstable, only the
    # region's linear system
    args = ('simulate', '--model', CONNER, '--speed', '20', '--duration', '3')
    text, js = cli(*args), cli(*args, '--json')
    assert text.returncode == 0 and js.returncode == 0, text.stderr + js.stderr
    out = json.loads(js.stdout)
    assert out['regime'] == 'harmonic_lco' and out['final_region_growth_rate'] > 0, out
    assert f'regime: {out["regime"]}' in text.stdout
    line = next(s for s in text.stdout.splitlines() if s.startswith('regions:'))
    assert line.endswith('(unstable as a linear system)'), line
    assert f'final region {out["final_region"]}' in line


@pytest.mark.parametrize('args, needle', [
    (['simulate', '--speed', '-3', '--duration', '1'], 'positive'),
    (['simulate', '--speed', '10', '--duration', '1', '--initial', 'theta=1'], 'theta'),
    (['simulate', '--speed', '10', '--duration', '1', '--initial', 'alpha'], 'NAME=VALUE'),
    (['simulate', '--speed', '10', '--duration', '1', '--switching', 'magic'], 'magic'),
    (['flutter', '--sweep', 'K_gamma=0:1:3'], 'K_gamma'),
    (['flutter', '--sweep', 'K_beta=1:0:3'], 'STOP'),
    (['sweep', '--speeds', '1:2'], 'START:STOP:N'),
    (['simulate', '--model', 'nope.yaml', '--speed', '10', '--duration', '1'], 'nope.yaml'),
])
@pytest.mark.process
def test_bad_arguments_exit_2_without_traceback(args, needle):
    p = cli(*args)
    assert p.returncode == 2
    assert needle in p.stderr
    assert 'Traceback' not in p.stderr


@pytest.mark.process
def test_failed_run_leaves_no_partial_output(tmp_path):
    out = tmp_path / 'run.csv'
    p = cli('simulate', '--model', CONNER, '--speed', '10', '--duration', '1',
            '--initial', 'theta=1', '--out', str(out))
    assert p.returncode == 2
    assert not out.exists()
    assert os.listdir(tmp_path) == []


@pytest.mark.process
def test_sweep_relative_json(tmp_path):
    p = cli('sweep', '--model', CONNER, '--speeds', '0.15:0.75:3', '--relative', '--duration',
            '20', '--json', '--plot', str(tmp_path / 'fig7.png'))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    regimes = [pt['regime'] for pt in out['points']]
    assert regimes[0] == 'decay' and regimes[-1] == 'harmonic_lco'
    assert (tmp_path / 'fig7.png').stat().st_size > 10000


def test_launch_file_and_package_metadata():
    # launch/launch_ros are not on PyPI: check the launch file compiles and names the real
    # executables, and that setup.cfg puts the scripts where `ros2 run` looks for them
    import configparser
    import xml.etree.ElementTree as ET
    launch = os.path.join(ROOT, 'launch', 'aeroservo_sim.launch.py')
    source = open(launch).read()
    compile(source, launch, 'exec')
    for exe in ('plant_node', 'controller_node', 'disturbance_node'):
        assert f"executable='{exe}'" in source
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(ROOT, 'setup.cfg'))
    assert cfg['install']['install_scripts'] == '$base/lib/aeroservo_sim'
    pkg = ET.parse(os.path.join(ROOT, 'package.xml')).getroot()
    assert pkg.get('format') == '3'
    deps = {d.text for d in pkg.iter('exec_depend')}
    assert {'rclpy', 'std_msgs', 'std_srvs', 'rosgraph_msgs'} <= deps
    setup = open(os.path.join(ROOT, 'setup.py')).read()
    assert 'rclpy' not in setup.split('install_requires')[1].split(']')[0]
