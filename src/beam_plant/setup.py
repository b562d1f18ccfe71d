from setuptools import find_packages, setup

package_name = 'beam_plant'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # The shipped beam files, found by importlib.resources (beam_plant.beam_file).
    package_data={package_name: ['beams/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Beam Lab',
    maintainer_email='beam-lab@example.com',
    description='Simulated piezo-actuated cantilever beam: beam models and the plant node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'plant = beam_plant.plant_node:main',
        ],
    },
)
