from setuptools import find_packages, setup

package_name = 'halfcar_gym'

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
    description=('The half-car as a Gymnasium environment (halfcar/HalfCar-v0), its vector '
                 'environment, and a CMA-ES trainer of policy files.'),
    license='Apache-2.0',
)
