"""What every node shares (uav_wet_ros.node, uav_wet_ros.parameters): the model parameters it
declares, live parameters checked then applied, the log throttle, the executor choice."""
from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from uav_wet.errors import UserError
from uav_wet.params import load_params, Params

REPO = Path(__file__).resolve().parents[1]
P = Params()


@pytest.mark.ros
def test_declared_model_params_match_the_file(monkeypatch):
    """``--params-file`` overrides arrive as dotted parameters; the node rebuilds the very
    Params the core reads from the same file (every key declared, nothing else needed)."""

    import rclpy
    from rclpy.node import Node

    from uav_wet.params import ParamError
    from uav_wet_ros.parameters import declare_model_params, NODE_OPTIONS
    path = REPO / 'params' / 'paper_train.yaml'
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    for extra, error in ((['-p', 'scenario.n_slots:=7'], None),
                         (['-p', 'scenario.n_slotz:=7'], 'n_slotz'),
                         (['-p', 'senario.n_slots:=7'], 'senario')):
        ctx = rclpy.Context()
        rclpy.init(args=['x', '--ros-args', '--params-file', str(path), *extra], context=ctx,
                   domain_id=os.getpid() % 100 + 1)
        try:
            node = Node('probe', context=ctx, **NODE_OPTIONS)
            if error is not None:  # a misspelt key or group is named, not ignored
                with pytest.raises(ParamError, match=error):
                    declare_model_params(node)
                continue
            got = declare_model_params(node)
            want = load_params(path).replace(scenario={'n_slots': 7})
            assert got == want
            names = {p for p in node.list_parameters([], 0).names if '.' in p}
            assert len(names) == sum(len(v) for v in P.to_dict().values())
            assert node.describe_parameter('scenario.n_slots').read_only
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)


def test_live_parameters_validate_then_apply():
    """``declare(..., apply=...)``: live, checked at start and on every set (all or nothing);
    without ``apply``: read-only. A fake node stands in for rclpy's."""
    from types import SimpleNamespace

    from uav_wet_ros import parameters as prm


    class FakeNode:
        def __init__(self, overrides):
            self.overrides, self.declared, self.callbacks = overrides, {}, []

        def has_parameter(self, name):
            return name in self.declared

        def declare_parameter(self, name, default, desc):
            self.declared[name] = desc
            return SimpleNamespace(value=self.overrides.get(name, default))

        def add_on_set_parameters_callback(self, cb):
            self.callbacks.append(cb)

    applied = []
    node = FakeNode({'rate': 4.0})
    assert prm.declare(node, 'seed', 0, 'the seed', bounds=(0, prm.INT_MAX)) == 0
    assert node.declared['seed'].read_only and not node.callbacks
    r, = node.declared['seed'].integer_range
    assert (r.from_value, r.to_value, r.step) == (0, 2**63 - 1, 1)
    assert node.declared['seed'].additional_constraints == 'in [0, 9.22337e+18]'
    assert prm.declare(node, 'wait', 5.0, 's', bounds=(0.0, 3600.0)) == 5.0
    r, = node.declared['wait'].floating_point_range
    assert (r.from_value, r.to_value) == (0.0, 3600.0)
    with pytest.raises(TypeError, match='finite bounds'):  # a number without its range
        prm.declare(node, 'loose', 1.0, 'unbounded')
    with pytest.raises(TypeError, match='finite bounds'):
        prm.declare(node, 'loose', 1.0, 'unbounded', bounds=(0.0, math.inf))
    never = lambda v: None if v != 7.0 else 'not seven'  # noqa: E731
    assert prm.declare(node, 'rate', 10.0, 'slots/s', constraints='realtime',
                       bounds=(0.01, 1000.0), check=never, apply=applied.append) == 4.0
    assert not node.declared['rate'].read_only
    assert node.declared['rate'].additional_constraints == 'realtime; in [0.01, 1000]'
    cb, = node.callbacks
    p = lambda name, value: SimpleNamespace(name=name, value=value)  # noqa: E731
    for bad, why in ((-1.0, 'must be in [0.01, 1000]'), (math.nan, 'finite'),
                     (math.inf, 'finite'), (1e-310, 'subnormal'), (1e10, 'must be in'),
                     (7.0, 'not seven'), ('fast', 'must be a number')):
        res = cb([p('rate', 20.0), p('rate', bad)])
        assert not res.successful and why in res.reason and applied == [], (bad, res.reason)
    assert cb([p('rate', 20.0), p('other', 1)]).successful and applied == [20.0]
    for start in (-2.0, math.inf, 1e-300):
        with pytest.raises(UserError, match=r'parameter rate: value .* is not allowed; must be'):
            prm.declare(FakeNode({'rate': start}), 'rate', 10.0, 'slots/s',
                        bounds=(0.01, 1000.0), apply=applied.append)


def test_throttle_logs_first_then_once_per_period_with_the_count():
    from uav_wet_ros.node import Throttle
    th = Throttle(5.0)
    assert th.allow('a', 0.0) == 0  # the first: logged, nothing held back
    assert th.allow('a', 1.0) is None and th.allow('a', 4.9) is None
    assert th.allow('b', 2.0) == 0  # keys are apart
    assert th.allow('a', 5.0) == 2  # logged, with the two held back
    assert th.allow('a', 6.0) is None
    assert Throttle(0.0).allow('a', 0.0) == 0 and Throttle(0.0).allow('a', 0.0) == 0


def test_executor_choice(monkeypatch):
    """Nodes that ask for it (every node of the graph, the world included) spin rclpy's C++
    events executor (in rclpy 9 and 7.1); any node with UAV_WET_EXECUTOR=single gets the Python
    single-threaded one, and so does a node that removes readers on rclpy 7 (Jazzy)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from uav_wet_ros.node import _executor
    from uav_wet_ros.uav_agent import UavAgent
    from uav_wet_ros.world_sim import WorldSim

    assert UavAgent.EVENTS_EXECUTOR and WorldSim.EVENTS_EXECUTOR

    class Asks:
        EVENTS_EXECUTOR = True

    rclpy.init()
    try:
        monkeypatch.delenv('UAV_WET_EXECUTOR', raising=False)
        assert not isinstance(_executor(Asks(), SingleThreadedExecutor), SingleThreadedExecutor)
        assert isinstance(_executor(object(), SingleThreadedExecutor), SingleThreadedExecutor)
        monkeypatch.setenv('UAV_WET_EXECUTOR', 'single')
        assert isinstance(_executor(Asks(), SingleThreadedExecutor), SingleThreadedExecutor)
        monkeypatch.delenv('UAV_WET_EXECUTOR')

        class Removes(Asks):
            REMOVES_READERS = True  # as the world: not under rclpy 7's events executor

        from uav_wet_ros.wire.subscriptions import NATIVE
        got = _executor(Removes(), SingleThreadedExecutor)
        assert isinstance(got, SingleThreadedExecutor) == (not NATIVE)
        assert WorldSim.REMOVES_READERS and not getattr(UavAgent, 'REMOVES_READERS', False)
    finally:
        rclpy.shutdown()
