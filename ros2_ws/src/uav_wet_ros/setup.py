"""ROS 2 nodes of uav-wet (ament_python): thin rclpy wrappers around the core ``uav_wet``."""
from setuptools import find_packages, setup

package_name = 'uav_wet_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['wire/fastdds_profiles.xml', 'wire/fastdds_loopback.xml',
                                 'view/web/view.html', 'view/web/foxglove_layout.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='uav-wet developers',
    maintainer_email='dev@uav-wet.invalid',
    description='ROS 2 nodes of uav-wet: world simulator, one agent per UAV, central controller.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'world_sim = uav_wet_ros.world_sim:main',
        'uav_agent = uav_wet_ros.uav_agent:main',
        'central_controller = uav_wet_ros.central_controller:main',
        'recorder = uav_wet_ros.recorder:main',
        'viz = uav_wet_ros.viz:main',
        'system_manager = uav_wet_ros.system_manager:main',
    ]},
)
