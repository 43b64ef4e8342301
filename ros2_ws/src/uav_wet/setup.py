"""Core package: installs with plain pip and as an ament_python package under colcon."""
from setuptools import find_packages, setup

package_name = 'uav_wet'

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
    maintainer='uav-wet developers',
    maintainer_email='dev@uav-wet.invalid',
    description='Multi-UAV on-demand wireless energy transfer: model, simulator, MAGRL.',
    license='Apache-2.0',
    entry_points={'console_scripts': ['uav-wet = uav_wet.cli:main']},
)
