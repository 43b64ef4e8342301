"""``central_controller``: collects every slot's experience tuple (o, a, r, o', Z, Z').

Subscribes to the world's ``global/observation`` (o[t] for t = 0..T), ``global/action`` (the
actions the world applied in slot t, with the substituted flags) and ``global/reward`` (r[t]),
joins them by their tag [run, episode, slot], computes the similarity matrices Z[t], Z[t+1]
(eq. 12, the core's :func:`uav_wet.sim.physics.similarity`) and appends one record per slot to
``experience_path`` (format: :mod:`uav_wet_ros.experience`). Training over ROS 2 (the paper's
central controller also learning) builds on this stream.
"""
from __future__ import annotations

from functools import partial

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from uav_wet.sim import physics as ph
from uav_wet_ros import interface as itf
from uav_wet_ros.experience import ExperienceWriter

Tag = tuple[int, int, int]


class CentralController(Node):
    """The controller node; see the module docstring."""

    def __init__(self):
        super().__init__('central_controller')
        self.params = itf.declare_model_params(self)
        path = itf.declare(self, 'experience_path', 'experience.uwx',
                           'append-only experience file (uav_wet_ros.experience)')
        s = self.params.scenario
        self.n_uavs, self.n_slots, self.obs_dim = s.n_uavs, s.n_slots, self.params.obs_dim
        self.writer = ExperienceWriter(path, self.params)
        self.obs: dict[Tag, np.ndarray] = {}
        self.act: dict[Tag, np.ndarray] = {}
        self.rew: dict[Tag, np.ndarray] = {}
        self.returns: dict[tuple[int, int], float] = {}
        qos = itf.qos_latched(256)  # as the world's: a late start still gets recent slots
        u, m = self.n_uavs, self.obs_dim
        self.create_subscription(Float64MultiArray, itf.GLOBAL_OBSERVATION,
                                 partial(self._on, self.obs, (u, m)), qos)
        self.create_subscription(Float64MultiArray, itf.GLOBAL_ACTION,
                                 partial(self._on, self.act, (u, 4)), qos)
        self.create_subscription(Float64MultiArray, itf.GLOBAL_REWARD,
                                 partial(self._on, self.rew, (u,)), qos)
        self.get_logger().info(f'recording experience to {path} '
                               f'({len(self.writer.keys)} records already there)')

    def _on(self, store: dict[Tag, np.ndarray], shape: tuple[int, ...],
            msg: Float64MultiArray) -> None:
        parsed = itf.untag(msg, int(np.prod(shape)))
        if parsed is None:
            self.get_logger().warning(f'malformed message for a {shape} array ignored')
            return
        tag, data = parsed
        store[tag] = data.reshape(shape)
        run, episode, t = tag
        self._complete((run, episode, t))
        if store is self.obs:
            self._complete((run, episode, t - 1))

    def _complete(self, tag: Tag) -> None:
        """Write slot ``tag`` once its o, a, r and o' are all there."""
        run, episode, t = tag
        nxt = (run, episode, t + 1)
        if not (tag in self.act and tag in self.rew and tag in self.obs and nxt in self.obs):
            return
        o, o2 = self.obs[tag], self.obs[nxt]
        act, rew = self.act.pop(tag), self.rew.pop(tag)
        rho2 = self.params.reward.similarity_rho2
        z, z2 = (ph.similarity(ph.pairwise_sq_dist(x[None, :, 0:2]), rho2)[0] for x in (o, o2))
        last = t + 1 >= self.n_slots
        self.writer.append({'run': run, 'episode': episode, 'slot': t, 'obs': o,
                            'action': act[:, :3], 'reward': rew, 'next_obs': o2, 'z': z,
                            'next_z': z2, 'terminated': 0.0, 'truncated': float(last),
                            'substituted': act[:, 3]})
        key = (run, episode)
        self.returns[key] = self.returns.get(key, 0.0) + float(rew.mean())
        del self.obs[tag]  # o[t+1] stays: it is the o of slot t + 1
        if last:
            self.obs.pop(nxt, None)
            self.get_logger().info(f'episode {episode} of run {run} recorded: team return '
                                   f'{self.returns.pop(key):.4f}, {self.writer.count} records '
                                   'written so far')
        self._prune(run, episode, t)

    def _prune(self, run: int, episode: int, t: int) -> None:
        """Forget parts of slots that can no longer complete (older episodes, lost messages)."""
        for store in (self.obs, self.act, self.rew):
            for old in [k for k in store if k[0] == run and (k[1], k[2]) < (episode, t - 1)]:
                del store[old]
            if len(store) > 4 * self.n_slots:  # other runs' leftovers
                for old in sorted(store)[:len(store) - 2 * self.n_slots]:
                    del store[old]

    def close(self) -> None:
        self.writer.close()


def main(args: list[str] | None = None) -> int:
    return itf.run_node('central_controller', CentralController, None, args)


if __name__ == '__main__':
    raise SystemExit(main())
