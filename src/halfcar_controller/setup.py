from setuptools import find_packages, setup

package_name = 'halfcar_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    package_data={package_name: ['policies/*.npz']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='halfcar maintainers',
    maintainer_email='halfcar@example.org',
    description=(
        'Suspension controllers (passive, PID, iPID, MFAFLC, skyhook, groundhook, hybrid, LQR, '
        'LQG, H-infinity, preview MPC, a policy file) and their interchangeable nodes.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'passive_node = halfcar_controller.passive_node:main',
            'pid_node = halfcar_controller.pid_node:main',
            'ipid_node = halfcar_controller.ipid_node:main',
            'mfaflc_node = halfcar_controller.mfaflc_node:main',
            'skyhook_node = halfcar_controller.skyhook_node:main',
            'groundhook_node = halfcar_controller.groundhook_node:main',
            'hybrid_node = halfcar_controller.hybrid_node:main',
            'lqr_node = halfcar_controller.lqr_node:main',
            'lqg_node = halfcar_controller.lqg_node:main',
            'hinf_node = halfcar_controller.hinf_node:main',
            'mpc_node = halfcar_controller.mpc_node:main',
            'policy_node = halfcar_controller.policy_node:main',
        ],
    },
)
