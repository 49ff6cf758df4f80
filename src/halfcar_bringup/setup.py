import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'halfcar_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['layouts/*.json', 'suites/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
        # the Foxglove layout of a run, also written into every bag halfcar records
        (os.path.join('share', package_name, 'layouts'), glob(package_name + '/layouts/*.json')),
        # the frozen benchmark suites of halfcar suite (docs/suite.md)
        (os.path.join('share', package_name, 'suites'), glob(package_name + '/suites/*.yaml')),
        # lib/<pkg>: where `ros2 run halfcar_bringup run_graph.sh` finds it (mode kept: executable)
        (os.path.join('lib', package_name), glob('scripts/*.sh')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='halfcar maintainers',
    maintainer_email='halfcar@example.org',
    description=(
        'Launch, configuration, the run path, metrics, studies, figures and the halfcar CLI.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'halfcar = halfcar_bringup.cli.launch:entry',
            'halfcar_composed = halfcar_bringup.composed:main',
            'halfcar_record = halfcar_bringup.record:main',
            'halfcar_swap = halfcar_bringup.swap:main',
        ],
    },
)
