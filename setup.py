"""ament_python package robot_2r: installable with pip or built with colcon."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'robot_2r'

NODES = {
    'plant': 'robot_2r.nodes.plant:main',
    'trajectory_generator': 'robot_2r.nodes.trajectory_generator:main',
    'impedance_controller': 'robot_2r.nodes.impedance_controller:main',
    'contact_emulator': 'robot_2r.nodes.contact_emulator:main',
    'arm_display': 'robot_2r.nodes.arm_display:main',
    'bag_recorder': 'robot_2r.nodes.bag_recorder:main',
}
TOOLS = {
    'robot-2r-sim': 'robot_2r.sim:main',
    'robot-2r-analyze': 'robot_2r.analysis.cli:main',
    'robot-2r-replay': 'robot_2r.replay.cli:main',
    'robot-2r-ros': 'robot_2r.rosctl.cli:main',
    'robot-2r-recover': 'robot_2r.recover:main',
    'robot-2r-sweep': 'robot_2r.sweep.cli:main',
    'robot-2r-view': 'robot_2r.view.cli:main',
    'robot-2r-tune': 'robot_2r.tune.cli:main',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml'))),
    ],
    install_requires=['setuptools', 'numpy', 'pyyaml', 'rosbags>=0.11'],
    zip_safe=True,
    maintainer='robot_2r developers',
    maintainer_email='robot_2r@example.com',
    description='A 2R collaborative arm simulated as a ROS 2 node suite in lockstep simulated time.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in {**NODES, **TOOLS}.items()],
        'pytest11': ['robot_2r = robot_2r.testing.plugin'],
    },
)
