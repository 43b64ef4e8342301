"""The whole uav-wet system: world_sim, one uav_agent per UAV in /uav0 .. /uav<n-1>, and the
central_controller, all reading the same parameter file.

    ros2 launch uav_wet_bringup system.launch.py params_file:=params/paper_test.yaml \\
        policy:=policies/paper_test

The nodes and their parameters come from ``uav_wet_ros.system.graph.system_nodes``, the description
that ``uav-wet up`` starts too (where the ROS 2 launch tools are not installed: they are not on
PyPI).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from uav_wet_ros.system import graph


def nodes(context):
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    return graph.launch_nodes(graph.system_nodes(
        arg('params_file'), arg('policy'), n_agents=graph.launch_int(arg('n_uavs'), 'n_uavs'),
        seed=graph.launch_int(arg('seed'), 'seed'), mode=arg('mode'),
        record_path=arg('record_path'),
        exit_after_episode=graph.launch_bool(arg('exit_after_episode'), 'exit_after_episode'),
        episodes=graph.launch_int(arg('episodes'), 'episodes'),
        experience_path=arg('experience_path'), stats_dir=arg('stats_dir'),
        **graph.observer_launch_values(arg)),
        arg('enclave_root'))


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('params_file', description='scenario parameter file (YAML)'),
        DeclareLaunchArgument('policy',
                              description='trained policy folder or file, or a baseline: '
                              'hover, random, greedy, planner'),
        DeclareLaunchArgument('n_uavs', default_value='',
                              description="agent processes (default: the params file's "
                              'scenario.n_uavs; fewer leave the others hovering)'),
        DeclareLaunchArgument('seed', default_value='0', description='episode seed'),
        DeclareLaunchArgument('mode', default_value='lockstep', description='or realtime'),
        DeclareLaunchArgument('record_path', default_value='',
                              description='write each finished episode here (OUT.npz)'),
        DeclareLaunchArgument('exit_after_episode', default_value='false',
                              description='stop everything after the episodes'),
        DeclareLaunchArgument('episodes', default_value='1',
                              description='episodes before exit_after_episode stops'),
        DeclareLaunchArgument('experience_path', default_value='experience.uwx',
                              description="the central controller's experience file ('': no "
                              'controller)'),
        DeclareLaunchArgument('stats_dir', default_value='',
                              description='write per-node statistics (JSON) here'),
        *graph.observer_launch_arguments(),
        OpaqueFunction(function=nodes),
    ])
