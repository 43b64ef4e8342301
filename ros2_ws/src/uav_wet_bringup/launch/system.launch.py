"""The whole uav-wet system: world_sim, one uav_agent per UAV in /uav0 .. /uav<n-1>, and the
central_controller, all reading the same parameter file.

    ros2 launch uav_wet_bringup system.launch.py params_file:=params/paper_test.yaml \\
        policy:=policies/paper_test n_uavs:=2

``uav-wet up`` starts the same processes with the same arguments where the ROS 2 launch tools
are not installed (they are not on PyPI).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def agents(context):
    """One uav_agent process per UAV, namespace /uav<k> (n_uavs is only known at launch)."""
    n = int(LaunchConfiguration('n_uavs').perform(context))
    return [Node(package='uav_wet_ros', executable='uav_agent', name='uav_agent',
                 namespace=f'uav{k}', output='screen',
                 parameters=[LaunchConfiguration('params_file'), {
                     'policy': LaunchConfiguration('policy'),
                     'seed': ParameterValue(LaunchConfiguration('seed'), value_type=int)}])
            for k in range(n)]


def generate_launch_description():
    params_file = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', description='scenario parameter file (YAML)'),
        DeclareLaunchArgument('policy',
                              description='trained policy folder or file, or a baseline: '
                              'hover, random, greedy, planner'),
        DeclareLaunchArgument('n_uavs', default_value='2',
                              description='agent processes; scenario.n_uavs of params_file'),
        DeclareLaunchArgument('seed', default_value='0', description='episode seed'),
        DeclareLaunchArgument('mode', default_value='lockstep', description='or realtime'),
        DeclareLaunchArgument('record_path', default_value='',
                              description='write each finished episode here (OUT.npz)'),
        DeclareLaunchArgument('exit_after_episode', default_value='false',
                              description='stop everything after the episode'),
        DeclareLaunchArgument('experience_path', default_value='experience.uwx',
                              description="the central controller's experience file"),
        Node(package='uav_wet_ros', executable='world_sim', name='world_sim', output='screen',
             parameters=[params_file, {
                 'seed': ParameterValue(LaunchConfiguration('seed'), value_type=int),
                 'mode': LaunchConfiguration('mode'),
                 'record_path': ParameterValue(LaunchConfiguration('record_path'),
                                               value_type=str),
                 'exit_after_episode': ParameterValue(LaunchConfiguration('exit_after_episode'),
                                                      value_type=bool),
                 'wait_for_controller': True}],
             on_exit=Shutdown(reason='world_sim exited')),
        OpaqueFunction(function=agents),
        Node(package='uav_wet_ros', executable='central_controller', name='central_controller',
             output='screen',
             parameters=[params_file, {
                 'experience_path': LaunchConfiguration('experience_path')}]),
    ])
