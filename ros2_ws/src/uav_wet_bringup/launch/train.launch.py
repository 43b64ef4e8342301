"""Distributed MAGRL training: ``sims`` simulators (world_sim in /sim<j> with its UAV agents in
/sim<j>/uav<k>, exploring) and one central_controller that learns and broadcasts the actors.

    ros2 launch uav_wet_bringup train.launch.py params_file:=params/paper_test.yaml sims:=2 \\
        out:=runs/distributed

Settings of the run go to the controller as ``train.<name>`` parameters (every flag of
``uav-wet train``); put them in a YAML file given as ``train_params_file``. The worlds run the
scenario file as it is, also when the run trains on a re-weighted reward (``train.train_xi0``,
``train.train_xi2``, a -hoe method): the controller derives that reward from each recorded slot
itself. ``uav-wet up --train`` starts the same graph
(``uav_wet_ros.system.graph.training_nodes``).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from uav_wet_ros.system import graph


def nodes(context):
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    def files(name: str) -> tuple[str, ...]:
        return (arg(name),) if arg(name) else ()

    return graph.launch_nodes(graph.training_nodes(
        arg('params_file'), sims=graph.launch_int(arg('sims'), 'sims'),
        n_uavs=graph.launch_int(arg('n_uavs'), 'n_uavs'),
        seed=graph.launch_int(arg('seed'), 'seed'), out=arg('out'),
        stats_dir=arg('stats_dir'), world_files=files('world_params_file'),
        train_files=files('train_params_file'), **graph.observer_launch_values(arg)),
        arg('enclave_root'))


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('params_file', description='scenario parameter file (YAML)'),
        DeclareLaunchArgument('sims', default_value='1', description='simulators'),
        DeclareLaunchArgument('n_uavs', default_value='',
                              description='agents per simulator: scenario.n_uavs (the default)'),
        DeclareLaunchArgument('seed', default_value='0', description='base seed'),
        DeclareLaunchArgument('out', default_value='runs/distributed',
                              description="the controller's run folder"),
        DeclareLaunchArgument('stats_dir', default_value='',
                              description='write per-node statistics (JSON) here'),
        DeclareLaunchArgument('train_params_file', default_value='',
                              description="YAML with the controller's train.* parameters"),
        DeclareLaunchArgument('world_params_file', default_value='',
                              description='YAML with more world_sim parameters, e.g. '
                                          'slot_timeout'),
        *graph.observer_launch_arguments(),
        OpaqueFunction(function=nodes),
    ])
