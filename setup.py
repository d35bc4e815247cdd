"""Packaging for excavator_dynamics: the same tree builds with colcon (ament_python) and installs with pip."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'excavator_dynamics'

# The ROS 2 client library and messages: from the distribution in a colcon workspace, from the ROS 2 wheels
# on a machine with no ROS: Kilted (`pip install .[ros]`) or Jazzy (`.[jazzy]`; its bare rclpy wheel lacks
# librmw_fastrtps_cpp.so without the [fastrtps] extra). They are extras so that neither path breaks the other.
ROS_PACKAGES = ('rclpy[fastrtps]', 'std-msgs', 'sensor-msgs', 'geometry-msgs', 'nav-msgs', 'std-srvs',
                'rosgraph-msgs', 'trajectory-msgs', 'diagnostic-msgs')

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml') + glob('config/*.xml'))),
        (f'share/{PACKAGE}/launch', sorted(glob('launch/*.launch.py'))),
        (f'share/{PACKAGE}/rviz', sorted(glob('rviz/*.rviz'))),
        (f'share/{PACKAGE}/foxglove', sorted(glob('foxglove/*.json'))),
    ],
    python_requires='>=3.10',
    install_requires=['numpy>=1.24', 'scipy>=1.10', 'PyYAML>=6', 'numba>=0.58', 'rosbags>=0.10',
                      'mcap>=1.1', 'mcap-ros2-support>=0.5'],
    extras_require={
        'ros': [f'ros-{name}' for name in ROS_PACKAGES],
        'jazzy': [f'ros-jazzy-{name}' for name in ROS_PACKAGES],
        'view': ['foxglove-sdk>=0.30'],
        'colcon': ['colcon-common-extensions'],
        # pytest-xdist: `make test` runs the suite on two processes (PYTEST_WORKERS)
        'test': ['pytest', 'pytest-xdist', 'pin', 'mujoco', 'catkin_pkg', 'websockets', 'protobuf', 'ruff>=0.6',
                 'allantools>=2019.9', 'mypy>=2.4', 'types-PyYAML',
                 'pymap3d>=3'],     # pymap3d: an independent check of the GNSS geodesy (test_sensors.py)
        # the node's `sensors: true` GNSS receiver (docs/sensors.md): geodetic coordinates from the local datum
        # (PROJ's topocentric conversion; pyproj 3.1+: thread-safe transformers)
        'sensors': ['pyproj>=3.1'],
        'plot': ['matplotlib'],
        # `excavator sweep --engine dask`: the cases as tasks of a Dask cluster (a LocalCluster by default)
        'dask': ['dask[distributed]>=2024.1'],
        # `excavator sweep --parquet`
        'parquet': ['pyarrow>=14'],
        # `excavator bench`: the references measured in the same run (MuJoCo's mj_step and rollout, pin.aba)
        'bench': ['mujoco>=3.1', 'pin'],
        # `make docs`: the site of docs/ with the API reference from the docstrings (mkdocs.yml)
        'docs': ['mkdocs>=1.6,<2', 'mkdocs-material>=9,<10', 'mkdocstrings[python]>=1,<2'],
    },
    zip_safe=True,
    maintainer='excavator_dynamics developers',
    maintainer_email='excavator-dynamics@users.noreply.github.com',
    description='Hydraulic excavator dynamics (Kane\'s equations, Salinic et al. 2014) and its ROS 2 simulator node',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'excavator_sim = excavator_dynamics.ros.entry_points:excavator_sim',
            'excavator = excavator_dynamics.cli:main',
            'excavator_commander = excavator_dynamics.ros.entry_points:excavator_commander',
            'excavator_controller = excavator_dynamics.ros.entry_points:excavator_controller',
        ],
    },
)
