"""What a ROS 2 install needs to build and run the workspace: package.xml dependencies that cover
the ROS packages the code imports (rosdep installs from them), the two distributions' pin sets,
and the Docker image for either distribution."""
from __future__ import annotations

from pathlib import Path
import re
import xml.etree.ElementTree as ET

import yaml

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'ros2_ws' / 'src'
DISTROS = ('kilted', 'jazzy')


def depends(pkg: str) -> set[str]:
    root = ET.parse(SRC / pkg / 'package.xml').getroot()
    return {e.text for tag in ('depend', 'exec_depend') for e in root.iter(tag)}


def imported_ros_packages(pkg: str) -> set[str]:
    names = set()
    for path in (SRC / pkg).rglob('*.py'):
        for m in re.finditer(r'^\s*(?:from|import) (\w+)', path.read_text(), re.M):
            name = m.group(1)
            if name == 'rclpy' or name.endswith(('_msgs', '_interfaces')):
                names.add(name)
    return names


def test_package_xml_declares_every_imported_ros_package():
    for pkg in ('uav_wet', 'uav_wet_ros'):
        missing = imported_ros_packages(pkg) - depends(pkg)
        assert not missing, f'{pkg}/package.xml lacks {sorted(missing)}'
    assert 'rclpy' not in imported_ros_packages('uav_wet')  # the core never imports ROS
    assert {'python3-numpy', 'python3-yaml'} <= depends('uav_wet')
    assert {'uav_wet', 'rclpy'} <= depends('uav_wet_ros')
    assert {'uav_wet_ros', 'launch', 'launch_ros'} <= depends('uav_wet_bringup')


def pins(path: Path) -> dict[str, str]:
    out = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith('#'):
            name, version = line.split('==')
            out[name.lower()] = version
    return out


def test_each_distribution_pins_its_ros_wheels_and_shares_the_rest():
    kilted, jazzy = pins(REPO / 'constraints.txt'), pins(REPO / 'constraints-jazzy.txt')
    assert kilted['ros-rclpy'].startswith('9.') and jazzy['ros-rclpy'].startswith('7.')
    assert 'ros-fastdds' in kilted and 'ros-fastrtps' in jazzy  # Fast DDS 3 / Fast DDS 2
    core = {k: v for k, v in kilted.items() if not k.startswith('ros-')}
    assert {k: jazzy.get(k) for k in core} == core  # numpy, torch, ... the same on both
    for distro in DISTROS:
        direct = pins(REPO / f'requirements-{distro}.txt')
        full = kilted if distro == 'kilted' else jazzy
        assert direct and all(full.get(k) == v for k, v in direct.items()), distro
    assert not any(k.startswith('ros-') for k in pins(REPO / 'requirements.txt'))


def test_docker_image_builds_for_either_distribution():
    text = (REPO / 'docker' / 'Dockerfile').read_text()
    assert re.search(r'^ARG ROS_DISTRO=kilted\nFROM ros:\$\{ROS_DISTRO\}-ros-base$', text, re.M)
    assert 'rosdep install --from-paths' in text
    for name in ('compose.yaml', 'compose.train.yaml'):
        compose = yaml.safe_load((REPO / 'docker' / name).read_text())
        node = compose['x-node']
        assert node['build']['args']['ROS_DISTRO'] == '${UAV_WET_ROS_DISTRO:-kilted}'
        assert node['image'] == 'uav-wet:${UAV_WET_ROS_DISTRO:-kilted}'
        # Exposure: their own internal network, a domain other than 0.
        assert node['networks'] == ['uav-wet'] and compose['networks']['uav-wet']['internal']
        assert node['environment']['ROS_DOMAIN_ID'] == '${ROS_DOMAIN_ID:-73}'


def test_compose_training_worlds_run_the_parameter_file():
    """The controller refuses experience from a world whose parameters differ from its file's:
    the compose worlds take no reward.* override (the training reward is the learner's)."""
    compose = yaml.safe_load((REPO / 'docker' / 'compose.train.yaml').read_text())
    worlds = [s['command'] for name, s in compose['services'].items() if name.startswith('world')]
    assert len(worlds) == 2 and not any('reward.' in c for c in worlds)
    assert 'train.train_xi2' in compose['services']['controller']['command']
