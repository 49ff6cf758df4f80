from setuptools import find_packages, setup

package_name = 'road_profile'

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
        'Road profiles: bump, sinusoid and ISO 8608 random roads, and the road node.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'road_node = road_profile.road_node:main',
        ],
    },
)
