"""Install aeroservo_sim (ament_python layout).

ROS 2 packages (rclpy, std_msgs, ...) are declared in package.xml and come from the system in a
ROS 2 install; for standalone use they are installed from ``requirements-kilted.txt`` or
``requirements-jazzy.txt`` (PyPI wheels).
"""
from glob import glob

from setuptools import find_packages, setup

package_name = 'aeroservo_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/models', glob('config/models/*.yaml')),
        ('share/' + package_name + '/config/models/sbw',
         glob('config/models/sbw/*.yaml') + glob('config/models/sbw/*.npz')),
        ('share/' + package_name + '/config/controllers', glob('config/controllers/*.yaml')),
        ('share/' + package_name + '/config/studies', glob('config/studies/*.yaml')),
    ],
    package_data={package_name: ['data/*']},
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'matplotlib', 'rosbags'],
    # optional features, each installed by `make test`: the compiled kernel (numba); the ZAERO /
    # Nastran importer's doublet-lattice aerodynamics (panelaero); studies (Dask distributed
    # runs the cases on all cores or on a cluster; pyarrow writes and reads the Parquet table);
    # and, by `make docs`, the documentation site (Sphinx with Markdown pages and numpydoc)
    extras_require={'test': ['pytest', 'hypothesis', 'ruff>=0.17,<0.18'], 'fast': ['numba'],
                    'zaero': ['panelaero'], 'study': ['dask', 'distributed', 'pyarrow'],
                    'docs': ['sphinx>=7,<9', 'myst-parser>=3,<5', 'numpydoc>=1.6,<2']},
    zip_safe=True,
    maintainer='aeroservo_sim developers',
    maintainer_email='dev@aeroservo-sim.invalid',
    description='Nonlinear aeroservoelastic simulation by the discrete state-space approach, '
                'on ROS 2',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'aeroservo-sim = aeroservo_sim.cli:main',
            'plant_node = aeroservo_sim.nodes.plant_node:main',
            'controller_node = aeroservo_sim.nodes.controller_node:main',
            'disturbance_node = aeroservo_sim.nodes.disturbance_node:main',
            'recorder_node = aeroservo_sim.nodes.recorder_node:main',
        ],
    },
)
