"""Distributed MAGRL training: ``sims`` simulators (world_sim in /sim<j> with its UAV agents in
/sim<j>/uav<k>, exploring) and one central_controller that learns and broadcasts the actors.

    ros2 launch uav_wet_bringup train.launch.py params_file:=params/paper_test.yaml sims:=2 \\
        out:=runs/distributed

Settings of the run go to the controller as ``train.<name>`` parameters (every flag of
``uav-wet train``); put them in a YAML file given as ``train_params_file``. Worlds here run the
parameter file's reward: when the run re-weights the training reward (``train.train_xi0``,
``train.train_xi2``, a -hoe method), give the worlds the same ``reward.*`` values in
``world_params_file``; the controller refuses experience from a world whose parameter digest
differs. ``uav-wet up --train`` starts the same processes and derives those overrides itself.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def nodes(context):
    n = int(LaunchConfiguration('sims').perform(context))
    u = int(LaunchConfiguration('n_uavs').perform(context))
    params_file = LaunchConfiguration('params_file').perform(context)
    world_extra = LaunchConfiguration('world_params_file').perform(context)
    train_extra = LaunchConfiguration('train_params_file').perform(context)
    seed = int(LaunchConfiguration('seed').perform(context))
    out = []
    for j in range(n):
        world_params = [params_file] + ([world_extra] if world_extra else []) + [
            {'seed': 10_000_000 * (j + 1) + seed, 'mode': 'lockstep',
             'wait_for_controller': True, 'markers': False}]
        out.append(Node(package='uav_wet_ros', executable='world_sim', name='world_sim',
                        namespace=f'sim{j}', output='screen', parameters=world_params))
        for k in range(u):
            out.append(Node(package='uav_wet_ros', executable='uav_agent', name='uav_agent',
                            namespace=f'sim{j}/uav{k}', output='screen',
                            parameters=[params_file, {'mode': 'train', 'policy': 'controller',
                                                      'seed': 1000 * seed + j}]))
    ctrl_params = [params_file] + ([train_extra] if train_extra else []) + [
        {'mode': 'train', 'sims': [f'/sim{j}' for j in range(n)],
         'out': LaunchConfiguration('out').perform(context), 'train.params': params_file}]
    out.append(Node(package='uav_wet_ros', executable='central_controller',
                    name='central_controller', output='screen', parameters=ctrl_params,
                    on_exit=Shutdown(reason='training finished')))
    return out


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('params_file', description='scenario parameter file (YAML)'),
        DeclareLaunchArgument('sims', default_value='1', description='simulators'),
        DeclareLaunchArgument('n_uavs', default_value='2',
                              description='agents per simulator: scenario.n_uavs'),
        DeclareLaunchArgument('seed', default_value='0', description='base seed'),
        DeclareLaunchArgument('out', default_value='runs/distributed',
                              description="the controller's run folder"),
        DeclareLaunchArgument('train_params_file', default_value='',
                              description="YAML with the controller's train.* parameters"),
        DeclareLaunchArgument('world_params_file', default_value='',
                              description="YAML with the worlds' reward.* overrides"),
        OpaqueFunction(function=nodes),
    ])
