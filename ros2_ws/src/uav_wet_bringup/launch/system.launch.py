"""The whole uav-wet system: world_sim, one uav_agent per UAV in /uav0 .. /uav<n-1>, and the
central_controller, all reading the same parameter file.

    ros2 launch uav_wet_bringup system.launch.py params_file:=params/paper_test.yaml \\
        policy:=policies/paper_test

The nodes and their parameters come from ``uav_wet_ros.system.graph.system_nodes``, the description
that ``uav-wet up`` starts too (where the ROS 2 launch tools are not installed: they are not on
PyPI). ``ros2 launch ... --show-args`` describes every argument. An empty argument is typed
``name:="''"`` (``ros2 launch`` refuses ``name:=``); a value of quotes only means empty
(``graph.launch_text``).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction

from uav_wet.act.baselines import BASELINES
from uav_wet_ros.system import graph


def nodes(context):
    arg = graph.launch_reader(context)
    return graph.launch_nodes(graph.split_nodes(graph.system_nodes(
        arg('params_file'), arg('policy'), n_agents=graph.launch_int(arg('n_uavs'), 'n_uavs'),
        seed=graph.launch_int(arg('seed'), 'seed'), mode=arg('mode'),
        record_path=arg('record_path'),
        exit_after_episode=graph.launch_bool(arg('exit_after_episode'), 'exit_after_episode'),
        episodes=graph.launch_int(arg('episodes'), 'episodes'),
        experience_path=arg('experience_path'), stats_dir=arg('stats_dir'),
        **graph.observer_launch_values(arg)), graph.parse_parts(arg('nodes'), 'nodes:=')),
        arg('enclave_root'))


def generate_launch_description():
    none = graph.none_value
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            description='the scenario parameter file (YAML, e.g. params/paper_test.yaml) that '
            'every node reads. Required'),
        DeclareLaunchArgument(
            'policy',
            description="what every UAV's agent flies: a trained policy folder or file (e.g. "
            f'policies/paper_test), or a baseline: {", ".join(BASELINES)}. Required'),
        DeclareLaunchArgument(
            'n_uavs', default_value='',
            description='how many agent processes: UAVs 0 .. n_uavs-1 get one (/uav0 ..) and '
            "the first slot waits for those only; the others hover with WET off unless steered "
            'by hand (ros2 topic pub, a command tagged [-1, -1, -1]). Default '
            f"{none('n_uavs')}: the params file's scenario.n_uavs"),
        DeclareLaunchArgument(
            'seed', default_value='0',
            description='episode e starts from the initial condition of uav-wet evaluate seed '
            '+ e; also the seed of random policies'),
        DeclareLaunchArgument(
            'mode', default_value='lockstep',
            description='lockstep or realtime. lockstep: a slot ends as soon as every agent has '
            'answered (or after slot_timeout s), as fast as the nodes run, the episode equal to '
            'uav-wet evaluate; realtime: a slot every 1/rate s of wall time (world parameter '
            'rate, 10 slots/s, live: ros2 param set /world_sim rate 5.0), with the commands that '
            'came in time. Default lockstep'),
        DeclareLaunchArgument(
            'record_path', default_value='',
            description='write each finished episode to this file (OUT.npz of uav-wet replay, '
            f"and OUT.inputs.npz beside it). Default {none('record_path')}: not written"),
        DeclareLaunchArgument(
            'exit_after_episode', default_value='false',
            description='true: every node stops after `episodes` episodes; false: episodes '
            'follow each other until Ctrl-C'),
        DeclareLaunchArgument(
            'episodes', default_value='1',
            description='how many episodes before exit_after_episode:=true stops the system'),
        DeclareLaunchArgument(
            'experience_path', default_value='',
            description="record every slot's (observation, action, reward) to this experience "
            'file: a central controller, which the world waits for before slot 0 (rotated at '
            f"256 MiB, the newest 4 segments kept). Default {none('experience_path')}: no "
            'controller, nothing written'),
        DeclareLaunchArgument(
            'stats_dir', default_value='',
            description="write each node's statistics (fault counts, slot timing; JSON) into "
            f"this folder. Default {none('stats_dir')}: none written"),
        *graph.observer_launch_arguments(),
        OpaqueFunction(function=nodes),
    ])
