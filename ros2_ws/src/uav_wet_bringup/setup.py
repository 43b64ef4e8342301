"""Launch files of uav-wet (ament_python; installed to share/uav_wet_bringup/launch)."""
from glob import glob

from setuptools import setup

package_name = 'uav_wet_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=[],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='uav-wet developers',
    maintainer_email='dev@uav-wet.invalid',
    description='Launch files of uav-wet.',
    license='Apache-2.0',
)
