"""The device-choice actor and its training levers: one arithmetic in numpy and torch, set
structure, policy files for any number of devices, the discrete-SAC update, demonstrations,
DAgger, the curricula over device counts and team sizes, and bit-exact resume across the
imitation phase."""
import csv
import json

import numpy as np
import pytest
import torch

from uav_wet.act.choice_actor import (
    choice_features,
    ChoiceActor,
    ChoiceConfig,
    forward,
    network_shapes,
)
from uav_wet.act.evaluate import evaluate
from uav_wet.act.options import all_option_actions, n_options, option_env_action
from uav_wet.act.policy_files import load_policy
from uav_wet.errors import UserError
from uav_wet.marl.choice_learner import nearest_option, velocity_action
from uav_wet.marl.choice_nets import ChoiceNet
from uav_wet.marl.export import save_agent_policy
from uav_wet.marl.learner import build_learner
from uav_wet.marl.settings import args_with
from uav_wet.marl.train import train
from uav_wet.params import dump_params, Params
from uav_wet.sim import VecEnv

torch.set_num_threads(1)

P = Params()  # the paper's test scenario: 2 UAVs, 3 devices, 200 m
SHORT = P.replace(scenario={'n_slots': 30})
# 5 devices for 2 UAVs in 300 m x 300 m within 15 slots: the planner and greedy serve every
# episode, an untrained choice actor none.
SMALL = P.replace(scenario={'n_slots': 15, 'n_devices': 5, 'area': [300.0, 300.0]})


def _state(params, n=6, seed=0):
    env = VecEnv(params, n, seed=seed, dtype=np.float64)
    obs = env.reset()
    for _ in range(3):  # somewhere into the episode, some devices charged
        obs, *_ = env.step(np.tile([[5.0, 0.3, 1.0]], (n, params.scenario.n_uavs, 1)))
    return obs, env.device_xy.copy(), env.state.t.copy()


def _random_weights(hidden, norm, seed=0):
    rng = np.random.default_rng(seed)
    return {k: rng.normal(0, 0.3, s).astype(np.float32)
            for k, s in network_shapes(hidden, 2, norm).items()}


@pytest.mark.parametrize('norm', [False, True])
def test_numpy_forward_equals_torch(norm):
    cfg = ChoiceConfig.from_params(P)
    tok, ctx = choice_features(*_state(P), cfg)
    w = _random_weights(16, norm)
    out_np, pooled_np = forward(w, tok, ctx)
    out_t, pooled_t = forward({k: torch.from_numpy(v) for k, v in w.items()},
                              torch.from_numpy(tok), torch.from_numpy(ctx), torch)
    np.testing.assert_allclose(out_np, out_t.numpy(), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(pooled_np, pooled_t.numpy(), rtol=1e-4, atol=1e-5)
    assert out_np.shape == (6, 2, n_options(3))


def test_device_order_does_not_matter():
    """A set network: permuting the devices permutes the device options' logits."""
    params = P.replace(scenario={'n_devices': 5})
    cfg = ChoiceConfig.from_params(params)
    obs, dev, t = _state(params)
    perm = np.array([3, 0, 4, 1, 2])
    i = 5
    obs_p = obs.copy()
    obs_p[..., 2:2 + i] = obs[..., 2:2 + i][..., perm]
    obs_p[..., 2 + i:2 + 2 * i] = obs[..., 2 + i:2 + 2 * i][..., perm]
    actor = ChoiceActor(_random_weights(16, False), cfg)
    a = actor.logits(obs, dev, t)
    b = actor.logits(obs_p, dev[:, perm], t)
    np.testing.assert_allclose(b[..., :2 * i].reshape(6, 2, i, 2),
                               a[..., :2 * i].reshape(6, 2, i, 2)[:, :, perm], rtol=1e-4,
                               atol=1e-5)
    np.testing.assert_allclose(b[..., 2 * i:], a[..., 2 * i:], rtol=1e-4, atol=1e-5)


def test_one_uav_decision_is_its_row_of_the_batch():
    cfg = ChoiceConfig.from_params(P)
    obs, dev, t = _state(P, n=1)
    actor = ChoiceActor(_random_weights(16, False, seed=3), cfg)
    full = actor.act(obs, dev, t)
    for k in range(2):
        np.testing.assert_array_equal(actor.act_one(k, obs[0, k], obs[0, :, 0:2], dev[0],
                                                    int(t[0])), full[0, k])
    rng = np.random.default_rng(0)
    seen = {actor.sample_one(0, obs[0, 0], obs[0, :, 0:2], dev[0], int(t[0]), rng)[1]
            for _ in range(200)}
    assert len(seen) > 1 and seen <= set(range(n_options(3)))


def test_stored_option_of_an_applied_action():
    """The controller stores, for a command a world applied, the option that gives it (or the
    nearest, for a substituted hover)."""
    cfg = ChoiceConfig.from_params(P)
    obs, dev, _ = _state(P)
    rng = np.random.default_rng(1)
    option = rng.integers(0, n_options(3), (6, 2))
    env = option_env_action(option, obs[..., 0:2], dev, cfg.options)
    a_norm, got = nearest_option(env, obs, dev, cfg)
    np.testing.assert_array_equal(option_env_action(got, obs[..., 0:2], dev, cfg.options), env)
    np.testing.assert_allclose(a_norm, velocity_action(env, 20.0))
    safe = np.tile([0.0, 0.0, -1.0], (6, 2, 1))
    _, got = nearest_option(safe, obs, dev, cfg)
    vel = velocity_action(all_option_actions(obs[..., 0:2], dev, cfg.options), 20.0)
    l1 = np.abs(vel[..., 0:2]).sum(-1)  # the distance to hovering of every option
    chosen = np.take_along_axis(l1, got[..., None], -1)[..., 0]
    assert (got % 2 == 0).all() and (chosen <= l1[..., 0::2].min(-1) + 1e-6).all()


def test_policy_files_serve_any_device_count_but_not_another_team_or_area(tmp_path):
    lr = build_learner(args_with('smoke', params='unused', out=str(tmp_path)), params=P)
    save_agent_policy(tmp_path / 'pol', lr.agent, P, lr.policy_info())
    cfg = json.loads((tmp_path / 'pol' / 'policy.json').read_text())
    assert cfg['actor']['kind'] == 'choice' and cfg['recipe'] == 'smoke'
    for i in (3, 6, 10):
        pol = load_policy(tmp_path / 'pol', P.replace(scenario={'n_devices': i}))
        r = evaluate(P.replace(scenario={'n_devices': i}), pol, 2, 0)
        assert len(r['episodes'][0]['satisfied']) == i
    with pytest.raises(UserError, match='n_uavs 2'):
        load_policy(tmp_path / 'pol', P.replace(scenario={'n_uavs': 3}))
    with pytest.raises(UserError, match='area'):
        load_policy(tmp_path / 'pol', P.replace(scenario={'area': [300.0, 300.0]}))
    with pytest.raises(UserError, match='params digest'):
        load_policy(tmp_path / 'pol', P.replace(reward={'xi0': 0.5}))


@pytest.mark.parametrize('method', ['magrl', 'magrl-g'])
def test_update_learns_on_a_fixed_batch(tmp_path, method):
    """The discrete-SAC update with the global critic, demonstrations, BC and LayerNorm
    critics: finite, and the critics fit a fixed batch."""
    args = args_with('smoke', params='unused', out=str(tmp_path), method=method,
                     demo_episodes=4, bc_weight=1.0, batch_size=64)
    lr = build_learner(args, params=SHORT)
    from uav_wet.marl.imitation import collect_demonstrations
    assert collect_demonstrations(lr) == 4 * 30 and len(lr.demo_buffer) == 120
    lr.buffer = lr.demo_buffer  # the planner's transitions as online data too
    batch = lr.sample()
    assert batch.demo.sum() == 32 and (batch.option[batch.demo > 0] >= 0).all()
    first = lr.agent.update(batch)
    for _ in range(60):
        last = lr.agent.update(batch)
    for k, v in last.items():
        assert torch.isfinite(v), k
    assert last['q_loss'] < first['q_loss'] and last['bc_loss'] < first['bc_loss']
    assert ('qg_loss' in last) == (method == 'magrl')


def test_dagger_learns_to_serve_a_small_scenario(tmp_path):
    """A short imitation run in CI time: from an untrained actor that serves nothing to one
    that serves most episodes of held-out seeds (the planner's choices, learnt)."""
    path = tmp_path / 'p.yaml'
    path.write_text(dump_params(SMALL))
    out = tmp_path / 'run'
    untrained = build_learner(args_with('smoke', params=str(path), out=str(tmp_path / 'u')))
    before = untrained.evaluate()
    summary = train(args_with('smoke', params=str(path), out=str(out), dagger_iterations=6,
                              dagger_envs=8, dagger_updates=150, dagger_batch=64,
                              choice_hidden=32, episodes=2, eval_episodes=20, progress=False))
    with (out / 'imitation.csv').open() as f:
        rounds = list(csv.DictReader(f))
    assert len(rounds) == 6 and float(rounds[-1]['accuracy']) > 0.7
    best = summary['best_eval']['all_satisfied_rate']
    assert before['all_satisfied_rate'] <= 0.2 and best >= 0.7, (before, summary['best_eval'])


@pytest.mark.parametrize('anchor', [{}, {'kl_weight': 1.0, 'kl_half_life': 3}])
def test_resume_across_imitation_and_rl_equals_uninterrupted(tmp_path, anchor):
    path = tmp_path / 'p.yaml'
    path.write_text(dump_params(SHORT))
    common = dict(params=str(path), dagger_iterations=2, demo_episodes=2, checkpoint_every=1,
                  eval_every=1, progress=False, **anchor)
    full, part = tmp_path / 'full', tmp_path / 'part'
    train(args_with('smoke', out=str(full), episodes=6, **common))
    train(args_with('smoke', out=str(part), episodes=2, **common))
    train(args_with('smoke', out=str(part), episodes=6, resume=True, **common))
    a = torch.load(full / 'checkpoint.pt', weights_only=True)
    b = torch.load(part / 'checkpoint.pt', weights_only=True)
    assert a['progress']['updates'] == b['progress']['updates'] > 0
    for k, v in a['agent']['nets'].items():
        assert torch.equal(v, b['agent']['nets'][k]), k
    for name in ('progress.csv', 'imitation.csv'):
        with (full / name).open() as f1, (part / name).open() as f2:
            r1, r2 = list(csv.DictReader(f1)), list(csv.DictReader(f2))
        assert [{k: v for k, v in r.items() if k != 'time_s'} for r in r1] == \
            [{k: v for k, v in r.items() if k != 'time_s'} for r in r2], name
    if anchor:  # the anchor's weight and divergence are in progress.csv
        assert bool(a['agent']['nets']['prior_set'])
        with (full / 'progress.csv').open() as f:
            rows = [r for r in csv.DictReader(f) if r['actor_loss'] != '']
        assert rows and all(float(r['kl_beta']) <= 1.0 and r['kl_prior'] != '' for r in rows)


def test_curriculum_over_device_counts_and_init_policy(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(dump_params(SHORT))
    out = tmp_path / 'cur'
    train(args_with('smoke', params=str(path), out=str(out), dagger_iterations=3,
                    device_counts='2,5', episodes=2, progress=False))
    ck = torch.load(out / 'checkpoint.pt', weights_only=True)
    data = ck['collector']['dagger_data']
    assert sorted(data) == ['2', '3', '5'] and all(data[k]['obs'] is not None for k in data)
    assert data['5']['obs'].shape[-1] == 2 * 5 + 3
    # --init-policy starts a run from that actor, and refuses another kind or size.
    lr = build_learner(args_with('smoke', params=str(path), out=str(tmp_path / 'i'),
                                 init_policy=str(out / 'policy')))
    arrays = ChoiceNet(16, 2)
    arrays.load_arrays(lr.agent.policy_arrays())
    saved = load_policy(out / 'policy', SHORT).actor.w
    for k, v in lr.agent.policy_arrays().items():
        np.testing.assert_array_equal(v, saved[k])
    with pytest.raises(UserError, match='sizes'):
        build_learner(args_with('smoke', params=str(path), out=str(tmp_path / 'j'),
                                choice_hidden=8, init_policy=str(out / 'policy')))
    with pytest.raises(UserError, match='mlp actor'):
        build_learner(args_with('smoke', params=str(path), out=str(tmp_path / 'k'),
                                actor='mlp', dagger_iterations=0, demo_episodes=0,
                                init_policy=str(out / 'policy')))
    with pytest.raises(UserError, match='device-counts'):
        build_learner(args_with('smoke', params=str(path), out=str(tmp_path / 'l'),
                                device_counts='2,x'))


def test_curriculum_over_team_sizes_gives_a_policy_for_every_team_between(tmp_path):
    """scenario_sizes: DAgger rounds cycle through (U, I) sizes, the evaluations pool them, the
    policy file declares the ranges it serves; in them it loads (a UAV's decision its row of the
    team's, also for a UAV index the training file never had), outside them it is refused with
    the range, and everything else must still match. A resumed run is the uninterrupted one."""
    path = tmp_path / 'p.yaml'
    path.write_text(dump_params(SHORT))
    common = dict(params=str(path), scenario_sizes='3x4,4x6', dagger_iterations=3,
                  checkpoint_every=1, progress=False)
    out, part = tmp_path / 'cur', tmp_path / 'part'
    train(args_with('smoke', out=str(out), episodes=2, **common))
    ck = torch.load(out / 'checkpoint.pt', weights_only=True)
    data = ck['collector']['dagger_data']
    assert sorted(data) == ['3', '3x4', '4x6'] and all(data[k]['obs'] is not None for k in data)
    assert data['4x6']['obs'].shape[-2:] == (4, 2 * 6 + 3)
    cfg = json.loads((out / 'policy' / 'policy.json').read_text())
    assert cfg['generalises'] == {'scenario.n_uavs': [2, 4], 'scenario.n_devices': [3, 6]}
    with (out / 'imitation.csv').open() as f:
        assert len(list(csv.DictReader(f))) == 3
    for u, i in ((2, 3), (3, 5), (4, 6)):
        params = SHORT.replace(scenario={'n_uavs': u, 'n_devices': i})
        pol = load_policy(out / 'policy', params)
        r = evaluate(params, pol, 2, 0)
        assert len(r['episodes'][0]['uav_battery_final']) == u
        obs, dev, t = _state(params, n=1)
        full = pol.actor.act(obs, dev, t)
        team = np.concatenate([obs[0, :, 0:2], obs[0, :, -1:]], axis=1)  # [x, y, B_u]
        loiter = np.full((1, u), 2 * i)  # every UAV on its orbit, spread over this team
        joint = option_env_action(loiter, obs[..., 0:2], dev, pol.actor.cfg.options)
        for k in range(u):
            np.testing.assert_array_equal(
                pol.actor.act_one(k, obs[0, k], team, dev[0], int(t[0])), full[0, k])
            np.testing.assert_array_equal(option_env_action(
                loiter[:, k:k + 1], obs[:, k:k + 1, 0:2], dev, pol.actor.cfg.options,
                np.array([k]), u)[0, 0], joint[0, k])
    with pytest.raises(UserError, match=r'n_uavs 5 \(parameters\) is outside the 2\.\.4'):
        load_policy(out / 'policy', SHORT.replace(scenario={'n_uavs': 5}))
    with pytest.raises(UserError, match=r'n_devices 7 \(parameters\) is outside the 3\.\.6'):
        load_policy(out / 'policy', SHORT.replace(scenario={'n_devices': 7}))
    with pytest.raises(UserError, match='area'):
        load_policy(out / 'policy', SHORT.replace(scenario={'n_uavs': 3, 'area': [300.0, 300.0]}))
    with pytest.raises(UserError, match='params digest'):
        load_policy(out / 'policy', SHORT.replace(scenario={'n_uavs': 3}, reward={'xi0': 0.5}))
    train(args_with('smoke', out=str(part), episodes=1, **common))
    train(args_with('smoke', out=str(part), episodes=2, resume=True, **common))
    b = torch.load(part / 'checkpoint.pt', weights_only=True)
    assert sorted(b['collector']['dagger_data']) == sorted(data)
    for k, v in ck['agent']['nets'].items():
        assert torch.equal(v, b['agent']['nets'][k]), k
    with pytest.raises(UserError, match='scenario-sizes'):
        build_learner(args_with('smoke', params=str(path), out=str(tmp_path / 'l'),
                                scenario_sizes='3x'))


def test_actor_warmup_trains_the_critics_alone_first(tmp_path):
    args = args_with('smoke', params='unused', out=str(tmp_path), demo_episodes=2,
                     actor_warmup=3)
    lr = build_learner(args, params=SHORT)
    from uav_wet.marl.imitation import collect_demonstrations
    collect_demonstrations(lr)
    lr.buffer = lr.demo_buffer
    before = {k: v.copy() for k, v in lr.agent.policy_arrays().items()}
    q_before = lr.agent.q[0].arrays()
    for _ in range(3):
        lr.agent.update(lr.sample())
    for k, v in lr.agent.policy_arrays().items():
        np.testing.assert_array_equal(v, before[k])
    assert any((v != q_before[k]).any() for k, v in lr.agent.q[0].arrays().items())
    lr.agent.update(lr.sample())
    assert any((v != before[k]).any() for k, v in lr.agent.policy_arrays().items())


def _refuses_a_negative_weight_and_the_mlp_actor(tmp_path, name):
    flag = name.replace('_', '-')
    with pytest.raises(UserError, match=f'{flag} must be >= 0'):
        build_learner(args_with('smoke', params='unused', out=str(tmp_path), **{name: -1.0}),
                      params=SHORT)
    with pytest.raises(UserError, match=f'--{flag} needs --actor choice'):
        build_learner(args_with('smoke', params='unused', out=str(tmp_path), **{name: 1.0},
                                actor='mlp', dagger_iterations=0), params=SHORT)


def test_cql_weight_holds_down_the_values_of_options_the_data_never_took(tmp_path):
    """CQL(H): from the same start and batches, the conservative term keeps logsumexp Q(s, .)
    nearer Q(s, a) of the batch than plain TD learning does, and it is off by default."""
    from uav_wet.marl.imitation import collect_demonstrations

    def gap_after(cql_weight):
        torch.manual_seed(0)
        args = args_with('smoke', params='unused', out=str(tmp_path), demo_episodes=2,
                         actor_warmup=100, cql_weight=cql_weight, seed=0)
        lr = build_learner(args, params=SHORT)
        collect_demonstrations(lr)
        lr.buffer = lr.demo_buffer
        stats = [lr.agent.update(lr.sample()) for _ in range(60)]
        return stats

    assert 'cql_gap' not in gap_after(0.0)[-1] and args_with('smoke').cql_weight == 0.0
    plain, conservative = gap_after(1e-9), gap_after(5.0)  # 1e-9: measured, without effect
    assert plain[0]['cql_gap'] == conservative[0]['cql_gap']  # the same start
    assert conservative[-1]['cql_gap'] < plain[-1]['cql_gap'] - 0.1
    _refuses_a_negative_weight_and_the_mlp_actor(tmp_path, 'cql_weight')


def test_kl_weight_anchors_the_actor_to_itself_as_rl_starts(tmp_path):
    """The KL anchor: pi_0 is the actor as it leaves the critics' warm-up (not before); from the
    same start and batches, a heavy anchor keeps KL(pi || pi_0) below what a light one allows;
    its weight halves every kl_half_life actor updates; it is off by default."""
    from uav_wet.marl.imitation import collect_demonstrations

    def run(kl_weight, n=40, half_life=0):
        torch.manual_seed(0)
        args = args_with('smoke', params='unused', out=str(tmp_path), demo_episodes=2,
                         actor_warmup=3, kl_weight=kl_weight, kl_half_life=half_life, seed=0,
                         actor_lr=3e-3)
        lr = build_learner(args, params=SHORT)
        collect_demonstrations(lr)
        lr.buffer = lr.demo_buffer
        agent = lr.agent
        with torch.no_grad():  # as init_policy does: weights loaded after the networks are built
            for w in agent.actor_net.parameters():
                w.add_(0.5)
        stats = []
        for i in range(n):
            if i == 3:
                start = {k: v.copy() for k, v in agent.policy_arrays().items()}
            stats.append(agent.update(lr.sample()))
            if i < 3:  # the actor waits: no anchor yet
                assert not bool(agent.prior_set) and 'kl_prior' not in stats[-1]
        prior = agent.prior_net.arrays()
        for k, v in start.items():  # pi_0 is the actor of the 4th update, the first to move it
            np.testing.assert_array_equal(prior[k], v)
        return agent, stats

    assert args_with('smoke').kl_weight == 0.0
    _, light = run(1e-6)
    _, heavy = run(10.0)
    assert light[3]['kl_prior'] == heavy[3]['kl_prior'] == 0.0  # pi = pi_0 when it is set
    assert heavy[-1]['kl_prior'] < 0.5 * light[-1]['kl_prior'], (heavy[-1], light[-1])
    agent, decaying = run(2.0, n=13, half_life=5)
    assert decaying[3]['kl_beta'] == 2.0 and agent.kl_beta() == pytest.approx(0.5)
    _refuses_a_negative_weight_and_the_mlp_actor(tmp_path, 'kl_weight')


def test_best_is_chosen_by_hoe_area_when_demand_changes():
    from uav_wet.marl.run import eval_score
    lucky = {'all_satisfied_rate': 0.2, 'battery_constraint_rate': 1.0, 'hoe_area_mean': 900.0}
    steady = {'all_satisfied_rate': 0.1, 'battery_constraint_rate': 1.0, 'hoe_area_mean': 700.0}
    assert eval_score(lucky) > eval_score(steady)  # static: every device served comes first
    assert eval_score(steady, dynamic=True) > eval_score(lucky, dynamic=True)
    broken = {**steady, 'battery_constraint_rate': 0.9, 'hoe_area_mean': 100.0}
    assert eval_score(lucky, dynamic=True) > eval_score(broken, dynamic=True)


@pytest.mark.parametrize('n_devices', [3, 6, 10])
def test_shipped_device_agnostic_actor_serves_any_device_count(n_devices):
    from pathlib import Path

    from uav_wet.params import load_params
    root = Path(__file__).resolve().parents[1]
    params = load_params(root / 'params' / 'paper_test.yaml').replace(
        scenario={'n_devices': n_devices})
    policy = load_policy(root / 'policies' / 'device_agnostic', params)
    r = evaluate(params, policy, 5, 7_000_000)['summary']
    assert r['all_satisfied_rate'] == 1.0 and r['battery_constraint_rate'] == 1.0


@pytest.mark.parametrize('team', [(2, 3), (3, 8), (6, 20), (8, 40)])
def test_shipped_any_team_actor_serves_teams_of_every_size(team):
    """policies/any_team on paper_test with other (U, I): every device and battery, and the
    ranges it declares refuse what lies beyond them."""
    from pathlib import Path

    from uav_wet.params import load_params
    root = Path(__file__).resolve().parents[1]
    params = load_params(root / 'params' / 'paper_test.yaml').replace(
        scenario={'n_uavs': team[0], 'n_devices': team[1]})
    policy = load_policy(root / 'policies' / 'any_team', params)
    r = evaluate(params, policy, 4, 7_000_000)['summary']
    assert r['all_satisfied_rate'] == 1.0 and r['battery_constraint_rate'] == 1.0
    with pytest.raises(UserError, match='outside the 2..8'):
        load_policy(root / 'policies' / 'any_team', params.replace(scenario={'n_uavs': 9}))


def test_shipped_large_actor_keeps_the_batteries_and_beats_greedy():
    from pathlib import Path

    from uav_wet.params import load_params
    root = Path(__file__).resolve().parents[1]
    params = load_params(root / 'params' / 'large.yaml')
    mine = evaluate(params, load_policy(root / 'policies' / 'large' / 'magrl', params), 3,
                    7_000_000)['summary']
    greedy = evaluate(params, 'greedy', 3, 7_000_000)['summary']
    assert mine['battery_constraint_rate'] == 1.0
    assert mine['hoe_area_mean'] < 0.9 * greedy['hoe_area_mean'], (mine, greedy)


def test_shipped_on_demand_actor_keeps_the_batteries_and_beats_greedy():
    """policies/on_demand/magrl where devices drain at hidden rates (the dynamics extension):
    every battery kept and a HoE area well below greedy's over the 300 slots."""
    from pathlib import Path

    from uav_wet.params import load_params
    root = Path(__file__).resolve().parents[1]
    params = load_params(root / 'params' / 'on_demand.yaml')
    assert params.dynamics.enabled
    mine = evaluate(params, load_policy(root / 'policies' / 'on_demand' / 'magrl', params), 3,
                    7_000_000)['summary']
    greedy = evaluate(params, 'greedy', 3, 7_000_000)['summary']
    assert mine['battery_constraint_rate'] == 1.0
    assert mine['hoe_area_mean'] < 0.8 * greedy['hoe_area_mean'], (mine, greedy)
    with pytest.raises(UserError, match='different scenario'):  # the static scenario's file
        load_policy(root / 'policies' / 'on_demand' / 'magrl',
                    load_params(root / 'params' / 'paper_test.yaml'))


def test_matching_decode_gives_each_device_to_one_uav():
    from uav_wet.act.choice_actor import decode
    rng = np.random.default_rng(0)
    scores = rng.normal(size=(200, 4, 2 * (3 + 1)))
    scores[:50, :, 0] = 10.0  # every UAV's favourite: device 0 (WET off)
    ind, mat = decode(scores), decode(scores, 'matching')
    np.testing.assert_array_equal(ind, scores.argmax(-1))
    dev = mat // 2
    for row in dev:
        taken = row[row < 3]
        assert len(taken) == len(set(taken.tolist()))  # a device to one UAV at most
    assert (dev[:50] == 0).sum(axis=1).tolist() == [1] * 50
    # Where the favourites do not collide, matching is the independent choice.
    free = [n for n in range(200) if len(set((ind[n] // 2)[ind[n] // 2 < 3].tolist()))
            == ((ind[n] // 2) < 3).sum()]
    np.testing.assert_array_equal(mat[free], ind[free])
    with pytest.raises(ValueError, match='decode'):
        decode(scores, 'auction')


def test_matching_decode_one_uav_decision_is_its_row_of_the_batch():
    """With matching, an agent needs the team's batteries too (team_state): then its decision
    is its row of the joint decoding, bit for bit."""
    import dataclasses
    params = P.replace(scenario={'n_uavs': 3, 'n_devices': 4})
    cfg = dataclasses.replace(ChoiceConfig.from_params(params), decode='matching')
    obs, dev, t = _state(params, n=1)
    actor = ChoiceActor(_random_weights(16, False, seed=5), cfg)
    full = actor.act(obs, dev, t)
    team = np.column_stack([obs[0, :, 0:2], obs[0, :, -1]])
    for k in range(3):
        np.testing.assert_array_equal(actor.act_one(k, obs[0, k], team, dev[0], int(t[0])),
                                      full[0, k])
