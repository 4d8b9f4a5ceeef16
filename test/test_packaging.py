"""The package as ROS 2 tooling sees it: rosdep keys for every import (package.xml), the
ament_python layout (setup.cfg, data files), and what a colcon build installs.
"""
import ast
import os
import sys
import xml.etree.ElementTree as ET

import pytest

from aeroservo_sim.testing import SOURCE_ROOT

# import name -> rosdep key (rosdistro's rosdep/base.yaml and python.yaml; ROS packages by
# their own name). A third-party import missing here fails the test: add it with its key.
ROSDEP = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'mpl_toolkits': 'python3-matplotlib',
    'rosbags': 'python3-rosbags-pip',
    'numba': 'python3-numba', 'pytest': 'python3-pytest', 'hypothesis': 'python3-hypothesis',
    'ament_index_python': 'ament_index_python', 'rclpy': 'rclpy', 'std_msgs': 'std_msgs',
    'std_srvs': 'std_srvs', 'rosgraph_msgs': 'rosgraph_msgs',
    'builtin_interfaces': 'builtin_interfaces', 'rcl_interfaces': 'rcl_interfaces',
    'diagnostic_msgs': 'diagnostic_msgs', 'sensor_msgs': 'sensor_msgs',
    'lifecycle_msgs': 'lifecycle_msgs', 'launch': 'launch', 'launch_ros': 'launch_ros',
}
# imports with no rosdep key, each optional (imported only by the feature that needs it) and
# installed with pip; the README says so
OPTIONAL_PIP = {
    'panelaero': 'import-zaero (doublet-lattice aerodynamics): pip install panelaero',
    'dask': "studies: pip install 'aeroservo_sim[study]'",
    'distributed': "studies: pip install 'aeroservo_sim[study]'",
    'pyarrow': "studies (the Parquet table): pip install 'aeroservo_sim[study]'",
    # the decompressors of bag recovery (bags/recovery.py): rosbags' own dependencies, so
    # whatever installs rosbags installs them; ``compression`` is the standard library's
    # from Python 3.14 on (backports.zstd before it)
    'lz4': 'bag recovery of lz4 chunks: installed with rosbags',
    'backports': 'bag recovery of zstd chunks (Python < 3.14): installed with rosbags',
    'compression': 'bag recovery of zstd chunks: the standard library from Python 3.14',
}


def _imports(folder):
    found = {}
    for root, _, files in os.walk(folder):
        for f in files:
            if not f.endswith('.py'):
                continue
            path = os.path.join(root, f)
            for node in ast.walk(ast.parse(open(path).read())):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                    names = [node.module]
                for n in names:
                    top = n.split('.')[0]
                    if top not in sys.stdlib_module_names and top != 'aeroservo_sim':
                        found.setdefault(top, os.path.relpath(path, SOURCE_ROOT))
    return found


def _declared(*tags):
    root = ET.parse(os.path.join(SOURCE_ROOT, 'package.xml')).getroot()
    return {e.text.strip() for tag in tags for e in root.iter(tag)}


def test_package_xml_format_3():
    root = ET.parse(os.path.join(SOURCE_ROOT, 'package.xml')).getroot()
    assert root.get('format') == '3' and root.find('name').text == 'aeroservo_sim'
    assert root.find('export/build_type').text == 'ament_python'


@pytest.mark.parametrize('folder, tags', [
    ('aeroservo_sim', ('exec_depend', 'depend')),
    ('launch', ('exec_depend', 'depend')),
    ('test', ('exec_depend', 'depend', 'test_depend')),
])
def test_every_import_has_a_declared_rosdep_key(folder, tags):
    declared = _declared(*tags)
    root = os.path.join(SOURCE_ROOT, folder)
    for name, where in sorted(_imports(root).items()):
        if name in OPTIONAL_PIP or os.path.isfile(os.path.join(root, f'{name}.py')):
            continue                  # (a sibling module: a test using another's helpers)
        assert name in ROSDEP, f'{where} imports {name!r}: give it a rosdep key in ROSDEP'
        assert ROSDEP[name] in declared, \
            f'{where} imports {name!r}, but package.xml has no <{tags[0]}>{ROSDEP[name]}<...>'


def test_no_ros_dependency_in_setup_py():
    # ROS packages come from package.xml (a ROS install provides them), not from pip
    text = open(os.path.join(SOURCE_ROOT, 'setup.py')).read()
    tree = ast.parse(text)
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, 'id', '') == 'setup')
    requires = next(k.value for k in call.keywords if k.arg == 'install_requires')
    names = {e.value.split('[')[0].split('>')[0].split('=')[0] for e in requires.elts}
    assert not names & set(ROSDEP) - {'numpy', 'scipy', 'yaml', 'matplotlib', 'rosbags'}
