"""``uav-wet bench decide``: how long one UAV takes to decide a slot, for a policy on a scenario.

What an agent node computes per slot: a learned choice actor its own option (``act_one`` from
its s_u, the team's state, the device map and the slot; the matching decoding reads the whole
team's scores, so it costs the team's forward pass); a baseline (greedy, the planner) the team's
joint decision, of which it takes its row (every agent computes the same). Episodes are rolled
out one at a time with the policy in control, each decision timed on its own.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np


def bench_decide(args: Any) -> dict[str, Any]:
    """``uav-wet bench decide --params P [--param K=V] --policy X``: milliseconds per UAV
    decision (median, 95th percentile, largest) over episodes of seeds ``--seed`` + k, at least
    one episode and then until ``--seconds`` or ``--episodes`` run out."""
    from uav_wet.act.evaluate import resolve_policy, stacked_initial_conditions
    from uav_wet.act.policy_files import MagrlPolicy
    from uav_wet.params import load_params, override
    from uav_wet.sim import VecEnv

    params = override(load_params(args.params), args.param)
    spec = args.policy or 'planner'
    policy = resolve_policy(spec, params, args.seed)
    per_uav = isinstance(policy, MagrlPolicy) and policy.kind == 'choice'
    s = params.scenario
    times: list[float] = []
    episodes = 0
    end = time.perf_counter() + args.seconds
    while episodes < max(1, args.episodes) and (episodes == 0 or time.perf_counter() < end):
        env = VecEnv(params, 1, dtype=np.float64, auto_reset=False)
        obs = env.reset(init=stacked_initial_conditions(params, 1, args.seed + episodes),
                        episode_seeds=[args.seed + episodes])
        policy.reset(1)
        for _ in range(s.n_slots):
            st = env.state
            if per_uav:
                team = np.concatenate([obs[0, :, 0:2], obs[0, :, -1:]], axis=1)
                rows = []
                for k in range(s.n_uavs):
                    t0 = time.perf_counter()
                    rows.append(policy.actor.act_one(k, obs[0, k], team, st.device_xy[0],
                                                     int(st.t[0])))
                    times.append(time.perf_counter() - t0)
                action = np.stack(rows)[None]
            else:
                t0 = time.perf_counter()
                action = policy.act(obs, st.device_xy, st.t)
                times.append(time.perf_counter() - t0)
            obs, *_ = env.step(action)
        episodes += 1
    ms = np.asarray(times) * 1e3
    return {'benchmark': 'decide', 'params': str(args.params), 'param': list(args.param),
            'policy': spec,
            'n_uavs': s.n_uavs, 'n_devices': s.n_devices, 'episodes': episodes,
            'seeds': [args.seed, args.seed + episodes - 1], 'decisions': int(ms.size),
            'decision': "one UAV's own option (act_one)" if per_uav else
                        "the team's joint decision each agent computes",
            'ms_median': round(float(np.median(ms)), 3),
            'ms_p95': round(float(np.percentile(ms, 95)), 3),
            'ms_max': round(float(ms.max()), 3)}
