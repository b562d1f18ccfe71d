from setuptools import find_packages, setup

package_name = 'beam_control'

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
    description='Vibration controllers for the piezo-actuated cantilever beam.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'controller = beam_control.controller_node:main',
            'excitation = beam_control.excitation_node:main',
        ],
    },
)
