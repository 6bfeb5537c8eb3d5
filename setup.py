"""Build file (ament_python). Tool configuration lives in pyproject.toml."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'stability_monitor'
ROS = [
    'ros-jazzy-rclpy',
    'ros-jazzy-std-msgs',
    'ros-jazzy-geometry-msgs',
    'ros-jazzy-sensor-msgs',
    'ros-jazzy-nav-msgs',
    'ros-jazzy-visualization-msgs',
    'ros-jazzy-diagnostic-msgs',
    'ros-jazzy-std-srvs',
    'ros-jazzy-rmw-fastrtps-cpp',
    'ros-jazzy-ament-index-python',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/urdf', glob('urdf/*.urdf')),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
        (f'share/{PACKAGE}/viewing', glob('viewing/*')),
    ],
    python_requires='>=3.10',
    install_requires=[
        'setuptools',
        'numpy>=1.24',
        'numba>=0.59',
        'pin>=3.0',
        'pyyaml>=6.0',
        'rosbags>=0.10',
        'mcap>=1.1',
        'matplotlib>=3.7',
        'rich>=13.0',
        'scipy>=1.10',
    ],
    extras_require={
        'ros': ROS,
        'sim': ['mujoco>=3.7'],  # HumanoidSim sets joint damping as a 3-vector (3.7 on)
        'test': ['pytest>=7.0', 'hypothesis>=6.80', 'ruff>=0.5', 'mypy>=1.8',
                 'colcon-common-extensions>=0.3', 'example-robot-data>=4.0', 'duckdb>=1.0'],
        'talos': ['example-robot-data>=4.0'],
        'fleet': ['pyarrow>=14.0', 'distributed>=2024.1'],
    },
    zip_safe=True,
    maintainer='stability_monitor maintainers',
    maintainer_email='maintainers@stability-monitor.invalid',
    description='Real-time postural stability monitor for bipeds and humanoids.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'stability-monitor = stability_monitor.cli:console',
            'stability_monitor_node = stability_monitor.ros.node:main',
        ],
    },
)
