"""Distributed MAGRL training: ``sims`` simulators (world_sim in /sim<j> with its UAV agents in
/sim<j>/uav<k>, exploring) and one central_controller that learns and broadcasts the actors.

    ros2 launch uav_wet_bringup train.launch.py params_file:=params/paper_test.yaml sims:=2 \\
        out:=runs/distributed

Settings of the run go to the controller as ``train.<name>`` parameters (every flag of
``uav-wet train``); put them in a YAML file given as ``train_params_file``. The worlds run the
scenario file as it is, also when the run trains on a re-weighted reward (``train.train_xi0``,
``train.train_xi2``, a -hoe method): the controller derives that reward from each recorded slot
itself. ``uav-wet up --train`` starts the same graph
(``uav_wet_ros.system.graph.training_nodes``). ``ros2 launch ... --show-args`` describes every
argument; an empty one is typed ``name:="''"``.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction

from uav_wet_ros.system import graph


def nodes(context):
    arg = graph.launch_reader(context)

    def files(name: str) -> tuple[str, ...]:
        return (arg(name),) if arg(name) else ()

    return graph.launch_nodes(graph.split_nodes(graph.training_nodes(
        arg('params_file'), sims=graph.launch_int(arg('sims'), 'sims'),
        n_uavs=graph.launch_int(arg('n_uavs'), 'n_uavs'),
        seed=graph.launch_int(arg('seed'), 'seed'), out=arg('out'),
        stats_dir=arg('stats_dir'), world_files=files('world_params_file'),
        train_files=files('train_params_file'), **graph.observer_launch_values(arg)),
        graph.parse_parts(arg('nodes'), 'nodes:=')),
        arg('enclave_root'))


def generate_launch_description():
    none = graph.none_value
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            description='the scenario parameter file (YAML, e.g. params/paper_test.yaml) that '
            'every world and agent reads; the controller trains on it. Required'),
        DeclareLaunchArgument(
            'sims', default_value='1',
            description='how many simulators (world_sim in /sim0 .., each with its agents) feed '
            'the one controller'),
        DeclareLaunchArgument(
            'n_uavs', default_value='',
            description="agents per simulator; training needs one per UAV, so only the params "
            f"file's scenario.n_uavs is allowed. Default {none('n_uavs')}: scenario.n_uavs"),
        DeclareLaunchArgument(
            'seed', default_value='0',
            description="the run's base seed: simulator j's episodes start at seed "
            '10000000 * (j + 1) + seed, its agents explore with seed 1000 * seed + j'),
        DeclareLaunchArgument(
            'out', default_value='runs/distributed',
            description="the controller's run folder (checkpoint.pt, policy/, progress.csv)"),
        DeclareLaunchArgument(
            'stats_dir', default_value='',
            description="write each node's statistics (JSON) into this folder. Default "
            f"{none('stats_dir')}: none written"),
        DeclareLaunchArgument(
            'train_params_file', default_value='',
            description="a YAML parameter file with the controller's train.* parameters (every "
            f"flag of uav-wet train). Default {none('train_params_file')}: uav-wet train's "
            'defaults'),
        DeclareLaunchArgument(
            'world_params_file', default_value='',
            description='a YAML parameter file with more world_sim parameters, e.g. '
            f"slot_timeout. Default {none('world_params_file')}: none"),
        *graph.observer_launch_arguments(),
        OpaqueFunction(function=nodes),
    ])
