from setuptools import find_packages, setup

package_name = 'halfcar_plant'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='halfcar maintainers',
    maintainer_email='halfcar@example.org',
    description=(
        'Nonlinear half-car plant (seed paper eqs. 1-10), RK4 at 1 kHz, and the plant node.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_node = halfcar_plant.plant_node:main',
        ],
    },
)
