"""Learning from the demonstrator: a demonstration buffer (RLPD) and DAgger rounds.

* :func:`collect_demonstrations` rolls the demonstrator (``planner`` or ``greedy``) out for
  ``demo_episodes`` episodes of the training scenario (the training reward, shaping included)
  into the learner's demonstration buffer, which then supplies ``demo_ratio`` of every
  mini-batch (Ball et al., "Efficient online RL with offline data", ICML 2023).
* :class:`Dagger` (Ross, Gordon & Bagnell 2011) trains the choice actor to choose as the
  planner does: each round rolls ``dagger_envs`` episodes out (the first with the planner in
  control, later ones with the actor's own choices), labels every visited state with the
  planner's option, and makes ``dagger_updates`` cross-entropy steps on all labels so far. The
  planner re-plans from any state the actor leads it to, so the labels say how to recover from
  the actor's own mistakes, which plain cloning never shows it. With ``device_counts`` and
  ``scenario_sizes`` the rounds cycle through scenarios with those device counts and team
  sizes (a curriculum over sizes, :func:`uav_wet.marl.learner.curriculum`).

Both use seeds spawned from the run's seed, and their state is part of the run's checkpoint.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from uav_wet.marl.learner import curriculum, Learner, size_params

# Share of states kept once every device is satisfied (they only teach "loiter").
_KEEP_DONE = 0.05


def demonstrator_policy(name: str, params: Any) -> Any:
    from uav_wet.act.baselines import make_baseline
    return make_baseline(name, params)


def collect_demonstrations(lr: Learner, batch: int = 32) -> int:
    """Fill ``lr.demo_buffer`` with ``demo_episodes`` demonstrator episodes; returns the number
    of transitions stored."""
    from uav_wet.act.mlp_actor import normalised_action
    from uav_wet.marl.choice_learner import velocity_action
    from uav_wet.sim import VecEnv

    a = lr.args
    params = lr.env_params
    t_max = params.scenario.n_slots
    rng = np.random.default_rng(lr.demo_seed)
    left = a.demo_episodes
    stored = 0
    while left > 0:
        n = min(batch, left)
        env = VecEnv(params, n, seed=int(rng.integers(2 ** 31)), dtype=np.float64,
                     auto_reset=False)
        obs = env.reset()
        policy = demonstrator_policy(a.demonstrator, params)
        policy.reset(n)
        z = env.similarity()
        dev = env.device_xy.astype(np.float32)
        for _ in range(t_max):
            t = env.state.t.astype(np.float32)
            action = policy.act(obs, env.state.device_xy, env.state.t)
            option = getattr(policy, 'last_option', None)
            if a.actor == 'choice':
                a_norm = velocity_action(action, params.scenario.max_speed)
            else:
                actor = lr.agent.actor
                a_norm = normalised_action(action, actor.max_speed, actor.heading_scale,
                                           actor.speed_map)
            next_obs, reward, term, trunc, info = env.step(action)
            f32 = np.float32
            lr.add(obs.astype(f32), a_norm.astype(f32), reward.astype(f32),
                   next_obs.astype(f32), z.astype(f32), info['similarity'].astype(f32),
                   term.astype(f32), trunc.astype(f32), dev, option=option, t=t,
                   buffer=lr.demo_buffer)
            obs, z = next_obs, info['similarity']
            stored += n
        left -= n
    return stored


class Dagger:
    """DAgger rounds for the choice actor (see the module docstring)."""

    def __init__(self, lr: Learner):
        import torch

        self.lr = lr
        a = lr.args
        self.sizes = curriculum(a, lr.params)
        self.rounds_done = 0
        self.data: dict[tuple[int, int], dict[str, list[np.ndarray]]] = {
            size: {'obs': [], 'dev': [], 't': [], 'label': []} for size in self.sizes}
        self.rng = np.random.default_rng(np.random.SeedSequence([lr.env_seed, 7]))
        self.optimizer = torch.optim.Adam(lr.agent.actor_net.parameters(), lr=a.dagger_lr)

    @property
    def done(self) -> bool:
        return self.rounds_done >= self.lr.args.dagger_iterations

    def params_for(self, size: tuple[int, int]) -> Any:
        return size_params(self.lr.env_params, size)

    def _key(self, size: tuple[int, int]) -> str:
        """A size's name in checkpoints: I alone for the file's U (as before team sizes)."""
        return str(size[1]) if size[0] == self.sizes[0][0] else f'{size[0]}x{size[1]}'

    def _size(self, key: str) -> tuple[int, int]:
        u, _, i = key.rpartition('x')
        return (int(u) if u else self.sizes[0][0], int(i))

    def states(self) -> int:
        return sum(len(v) for d in self.data.values() for v in d['label'])

    def round(self) -> dict[str, Any]:
        """One round: roll out, label, train. Returns the round's figures."""
        import torch

        from uav_wet.act.options import option_env_action
        from uav_wet.act.planner import PlannerPolicy
        from uav_wet.sim import VecEnv

        lr, a = self.lr, self.lr.args
        r = self.rounds_done
        size = self.sizes[r % len(self.sizes)]
        params = self.params_for(size)
        env = VecEnv(params, a.dagger_envs, seed=int(self.rng.integers(2 ** 31)),
                     dtype=np.float64, auto_reset=False)
        obs = env.reset()
        planner = PlannerPolicy(params)
        planner.reset(a.dagger_envs)
        cfg = lr.obs_config
        store = self.data[size]
        for _ in range(params.scenario.n_slots):
            st = env.state
            unsat = (st.device_battery < params.energy.device_threshold).any(axis=1)
            planner.act(obs, st.device_xy, st.t)
            label = planner.last_option
            keep = unsat | (self.rng.random(a.dagger_envs) < _KEEP_DONE)
            if keep.any():
                store['obs'].append(obs[keep].astype(np.float32))
                store['dev'].append(st.device_xy[keep].astype(np.float32))
                store['t'].append(st.t[keep].astype(np.float32))
                store['label'].append(label[keep].astype(np.int64))
            if r == 0:
                option = label
            else:
                option = lr.agent.act(obs, st.device_xy, st.t, deterministic=True)[2]
            obs, *_ = env.step(option_env_action(option, st.uav_xy, st.device_xy, cfg.options))
            if not unsat.any():
                break
        # Train on every label so far, the batch drawn from one size at a time.
        arrays = {i: {k: np.concatenate(v) for k, v in d.items()} for i, d in self.data.items()
                  if d['label']}
        counts = np.array([len(arrays[i]['label']) for i in arrays], dtype=np.float64)
        keys = list(arrays)
        loss = acc = 0.0
        for _ in range(a.dagger_updates):
            d = arrays[keys[int(self.rng.choice(len(keys), p=counts / counts.sum()))]]
            idx = self.rng.integers(0, len(d['label']), a.dagger_batch)
            tok, ctx = lr.agent.features(d['obs'][idx], d['dev'][idx], d['t'][idx])
            label = torch.from_numpy(d['label'][idx]).to(lr.agent.device)
            loss, acc = lr.agent.imitation_step(tok, ctx, label, self.optimizer)
        self.rounds_done += 1
        return {'round': self.rounds_done, 'states': int(counts.sum()),
                'updates': self.rounds_done * a.dagger_updates, 'loss': loss, 'accuracy': acc,
                'devices': size[1], 'uavs': size[0]}

    # -- checkpoint -----------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        import torch

        data = {self._key(size): {k: torch.from_numpy(np.concatenate(v)) if v else None
                                  for k, v in d.items()} for size, d in self.data.items()}
        return {'imitation_rounds': self.rounds_done, 'dagger_data': data,
                'dagger_rng': self.rng.bit_generator.state,
                'dagger_optimizer': self.optimizer.state_dict()}

    def load(self, state: dict[str, Any]) -> None:
        if 'imitation_rounds' not in state:
            return
        self.rounds_done = int(state['imitation_rounds'])
        for i, d in state['dagger_data'].items():
            self.data[self._size(i)] = {k: [v.numpy()] if v is not None else []
                                        for k, v in d.items()}
        self.rng.bit_generator.state = state['dagger_rng']
        self.optimizer.load_state_dict(state['dagger_optimizer'])


def run_dagger(run: Any, dagger: Dagger, progress: Any = None) -> None:
    """The DAgger rounds still to do, each evaluated (competing for ``best/``), logged to
    ``imitation.csv`` and checkpointed."""
    t0 = time.perf_counter()
    while not dagger.done and not run.time_up:
        fig = dagger.round()
        row = {k: fig[k] for k in ('round', 'states', 'updates', 'loss', 'accuracy')}
        row['time_s'] = round(run.train_s, 2)
        run._evaluate_into(row, run.train_s)
        run.log_imitation(row)
        run.checkpoint()
        if progress is not None:
            progress(fig, row, time.perf_counter() - t0)


__all__ = ['Dagger', 'collect_demonstrations', 'demonstrator_policy', 'run_dagger']
