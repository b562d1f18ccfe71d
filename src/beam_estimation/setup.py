from setuptools import find_packages, setup

package_name = 'beam_estimation'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Beam Lab',
    maintainer_email='beam-lab@example.com',
    description='State and modal estimators for the cantilever beam.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'differentiator = beam_estimation.differentiator_node:main',
            'one_mode_estimator = beam_estimation.one_mode_node:main',
            'multi_mode_estimator = beam_estimation.multi_mode_node:main',
            'unknown_dynamics_estimator = beam_estimation.unknown_dynamics_node:main',
        ],
    },
)
