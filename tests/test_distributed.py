"""Distributed training without a ROS graph: the weights codec, the inverse action map, the
numpy actor's sampling, and the StreamTrainer (update ratio, checkpoint + experience replay,
versions, refused settings)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from uav_wet.act.mlp_actor import env_action, normalised_action, NumpyActor
from uav_wet.act.weights import decode_weights, encode_weights
from uav_wet.errors import UserError
from uav_wet.marl.export import actor_arrays, policy_config
from uav_wet.marl.networks import Actor, ObsConfig
from uav_wet.marl.settings import Args
from uav_wet.marl.stream import StreamTrainer
from uav_wet.params import load_params
from uav_wet.records.experience import ExperienceWriter, read_experience
from uav_wet.sim import VecEnv

REPO = Path(__file__).resolve().parents[1]
PARAMS_FILE = str(REPO / 'params' / 'paper_test.yaml')
P = load_params(PARAMS_FILE)


def small_args(out: Path, **kw) -> Args:
    base = dict(params=PARAMS_FILE, out=str(out), episodes=40, n_envs=2, width=16, depth=2,
                global_hidden=16, att_dim=8, learning_starts=150, batch_size=32, eval_every=2,
                eval_episodes=2, progress=False, tensorboard=False)
    base.update(kw)
    return Args(**base)


def actor_parts(seed: int = 0, speed_map: str = 'affine'):
    torch.manual_seed(seed)
    obs = ObsConfig.from_params(P)
    actor = Actor(P.scenario.n_uavs, obs.dim, (16, 16), P.scenario.max_speed,
                  speed_map=speed_map)
    return actor, obs, policy_config(actor, obs, {'params_digest': P.digest()})


def test_weights_round_trip_and_garbage_refused():
    actor, _, config = actor_parts()
    arrays = actor_arrays(actor)
    data = encode_weights(config, arrays, version=7, run=42, explore='uniform')
    w = decode_weights(data)
    assert (w.version, w.run, w.explore) == (7, 42, 'uniform')
    assert w.config == config
    for k, v in arrays.items():
        np.testing.assert_array_equal(w.arrays[k], v)
    with pytest.raises(UserError, match='not an actor-weights message'):
        decode_weights(b'\x00' * 40)
    with pytest.raises(ValueError, match='explore'):
        encode_weights(config, arrays, 1, 1, explore='greedy')


@pytest.mark.parametrize('speed_map', ['affine', 'relu', 'cartesian'])
def test_normalised_action_inverts_env_action(speed_map):
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, (500, 3))
    if speed_map == 'cartesian':  # inside the unit disc the map is one to one
        a[:, :2] *= 0.99 / np.maximum(np.linalg.norm(a[:, :2], axis=1, keepdims=True), 1.0)
    if speed_map == 'relu':
        a[:, 0] = np.abs(a[:, 0])
    env = env_action(a, 20.0, 1.0, speed_map)
    back = normalised_action(env, 20.0, 1.0, speed_map)
    np.testing.assert_allclose(back, a, atol=1e-9)
    np.testing.assert_allclose(env_action(back, 20.0, 1.0, speed_map), env, atol=1e-9)
    # The world's safe action (hover, WET off) maps to a normalised action that gives it back.
    safe = normalised_action(np.array([0.0, 0.0, -1.0]), 20.0, 1.0, speed_map)
    np.testing.assert_allclose(env_action(safe, 20.0, 1.0, speed_map)[[0, 2]], [0.0, -1.0],
                               atol=1e-12)


def test_numpy_actor_samples_the_training_distribution():
    actor, obs_cfg, config = actor_parts(1)
    np_actor = NumpyActor.from_arrays(config, actor_arrays(actor))
    env = VecEnv(P, 1, seed=3)
    o = env.reset()
    dev = env.device_xy
    k = 1
    draws = np.stack([np_actor.sample_one(k, o[0, k], dev[0], np.random.default_rng(s))[1]
                      for s in range(2000)])
    x = torch.as_tensor(o, dtype=torch.float32)
    from uav_wet.marl.networks import actor_input
    feats = actor_input(x, torch.as_tensor(dev, dtype=torch.float32), obs_cfg, 'cpu')
    mean, log_std = actor(feats.transpose(0, 1))
    u = np.arctanh(np.clip(draws, -0.999999, 0.999999))  # pre-squash samples
    np.testing.assert_allclose(u.mean(0), mean[k, 0].detach().numpy(), atol=0.1)
    np.testing.assert_allclose(u.std(0), log_std[k, 0].exp().detach().numpy(), rtol=0.1)
    # Same generator state, same draw; the deterministic action is the tanh of the mean.
    a1 = np_actor.sample_one(k, o[0, k], dev[0], np.random.default_rng(9))
    a2 = np_actor.sample_one(k, o[0, k], dev[0], np.random.default_rng(9))
    np.testing.assert_array_equal(a1[0], a2[0])
    np.testing.assert_allclose(np_actor.act_one(k, o[0, k], dev[0]),
                               np_actor.to_env(np.tanh(mean[k, 0].detach().numpy())), atol=1e-5)


def stream(params, n_episodes: int, seed: int = 0, run: int = 5, first_episode: int = 0,
           dtype: type = np.float32):
    """Experience records of random-action episodes, as the controller's joiner emits them."""
    env = VecEnv(params, 1, seed=seed, auto_reset=False, dtype=dtype)
    rng = np.random.default_rng(seed)
    u = params.scenario.n_uavs
    for e in range(first_episode, first_episode + n_episodes):
        obs, z = env.reset(), env.similarity()
        dev = env.device_xy[0].copy()
        for t in range(params.scenario.n_slots):
            a = np.stack([rng.uniform(0, 20, u), rng.uniform(-3, 3, u), rng.uniform(-1, 1, u)],
                         -1)[None]
            o2, r, _, trunc, info = env.step(a)
            yield {'run': run, 'episode': e, 'slot': t, 'obs': obs[0], 'action': a[0],
                   'reward': r[0], 'next_obs': o2[0], 'z': z[0],
                   'next_z': info['similarity'][0], 'terminated': 0.0,
                   'truncated': float(trunc[0]), 'substituted': np.zeros(u), 'device_xy': dev}
            obs, z = o2, info['similarity']


def batch(rec: dict) -> dict:
    return {k: np.asarray(v)[None] for k, v in rec.items()}


def test_stream_trainer_update_ratio_rows_and_broadcasts(tmp_path):
    args = small_args(tmp_path / 'run')
    got = []
    tr = StreamTrainer(args, tmp_path / 'run' / 'x.uwx', lambda d, v: got.append(
        (v, decode_weights(d).explore)), publish_every=5, log=lambda m: None)
    assert got == [(1, 'uniform')]  # the warm-up broadcast, before any experience
    for rec in stream(P, 4):
        tr.add_records(batch(rec))
        tr.work(10)
    n = 4 * P.scenario.n_slots
    # train: updates_per_step per vector step of n_envs transitions, from learning_starts on
    assert tr.updates == int((n - args.learning_starts) * args.updates_per_step / args.n_envs)
    assert tr.iteration == 2  # one progress row per n_envs finished episodes
    versions = [v for v, _ in got]
    assert versions == list(range(1, len(versions) + 1))
    assert ('actor' in {e for _, e in got}) and got[-1][1] == 'actor'
    rows = (tmp_path / 'run' / 'progress.csv').read_text().splitlines()
    assert len(rows) == 3 and rows[2].startswith('2,4,')
    assert (tmp_path / 'run' / 'best' / 'policy.json').exists()


def test_a_diverged_learner_is_put_back_and_not_broadcast(tmp_path):
    """NaN in the learner's weights (a diverging update) is found before the next
    broadcast or checkpoint: the state of the last broadcast comes back, nothing is sent, the
    roll-back is counted; the next broadcast is finite and the learner goes on."""
    from safetensors.numpy import load
    import torch

    args = small_args(tmp_path / 'run')
    got = []
    logs = []
    tr = StreamTrainer(args, tmp_path / 'run' / 'x.uwx', lambda d, v: got.append((v, d)),
                       publish_every=5, log=logs.append)
    for rec in stream(P, 2):
        tr.add_records(batch(rec))
        tr.work(10)
    assert tr.updates > 0 and tr.good is not None
    good = dict(load(got[-1][1]))
    with torch.no_grad():
        next(tr.lr.agent.actor.parameters()).view(-1)[0] = float('nan')
    n = len(got)
    tr.publish()
    assert len(got) == n and tr.rolled_back == 1 and tr.stats()['rolled_back'] == 1
    assert 'diverged' in logs[-1]
    assert tr.healthy()  # the last broadcast's state is back
    tr.publish()
    now = dict(load(got[-1][1]))
    assert got[-1][0] == got[n - 1][0] + 1  # versions still consecutive
    for k in good:
        np.testing.assert_array_equal(now[k], good[k])
    with torch.no_grad():
        next(tr.lr.agent.actor.parameters()).view(-1)[0] = float('inf')
    tr.checkpoint()  # a checkpoint never holds a diverged state either
    assert tr.rolled_back == 2 and tr.healthy()


def test_a_damaged_checkpoint_is_a_one_line_error(tmp_path):
    """A checkpoint with a zeroed 4 KB block is refused by the SHA-256 recorded beside it
    (it used to resume and train); one cut short with no record is refused as unreadable; both
    name the file; an intact one resumes."""
    from uav_wet.act.checksum import digest_path

    args = small_args(tmp_path / 'run')
    tr = StreamTrainer(args, tmp_path / 'run' / 'x.uwx', None, log=lambda m: None)
    w = ExperienceWriter(tmp_path / 'run' / 'x.uwx', P)
    for rec in stream(P, 1):
        w.append(rec)  # committed first, as the controller does
        tr.add_records(batch(rec))
    w.close()
    tr.checkpoint()
    tr.close()
    ckpt = tmp_path / 'run' / 'checkpoint.pt'
    assert digest_path(ckpt).exists()
    good = ckpt.read_bytes()
    StreamTrainer(args, tmp_path / 'run' / 'x.uwx', None, log=lambda m: None).run.close()
    data = bytearray(good)
    mid = len(data) // 2
    data[mid:mid + 4096] = bytes(4096)
    ckpt.write_bytes(bytes(data))
    with pytest.raises(UserError, match=r"checkpoint\.pt' does not match its recorded SHA"):
        StreamTrainer(args, tmp_path / 'run' / 'x.uwx', None, log=lambda m: None)
    digest_path(ckpt).unlink()
    ckpt.write_bytes(good[:len(good) // 3])
    with pytest.raises(UserError, match=r"checkpoint .*checkpoint\.pt' is unreadable") as exc:
        StreamTrainer(args, tmp_path / 'run' / 'x.uwx', None, log=lambda m: None)
    assert '\n' not in str(exc.value)


def test_restart_replays_committed_experience_and_versions_grow(tmp_path):
    out = tmp_path / 'run'
    args = small_args(out)
    path = out / 'experience.uwx'
    tr = StreamTrainer(args, path, None, publish_every=5, log=lambda m: None)
    w = ExperienceWriter(path, P)
    recs = list(stream(P, 3))
    for rec in recs[:200]:
        w.append(rec)
        tr.add_records(batch(rec))
        tr.work(10)
    tr.checkpoint()
    ck_state = {k: v.clone() for k, v in tr.lr.agent.state_dict().items()}
    for rec in recs[200:]:  # committed to the file, then the controller dies
        w.append(rec)
        tr.add_records(batch(rec))
        tr.work(10)
    v_before = tr.version
    w.close()
    del tr

    logs = []
    tr2 = StreamTrainer(args, path, None, publish_every=5, log=logs.append)
    assert tr2.resumed and tr2.replayed == 100
    assert tr2.records == 300 and len(tr2.lr.buffer) == 300  # nothing committed is lost
    assert tr2.version == v_before + 1  # its first broadcast: above every earlier one
    # The networks are the checkpoint's (updates after it are lost, experience is not).
    for k, v in tr2.lr.agent.state_dict().items():
        assert torch.equal(v, ck_state[k]), k
    # A run folder with other settings is refused, naming them.
    with pytest.raises(UserError, match='width'):
        StreamTrainer(small_args(out, width=32), path, None, log=lambda m: None)


def test_restart_reads_rotated_experience_and_names_what_retention_deleted(tmp_path):
    """The experience file rotated into segments; a resume takes in the records
    after the checkpoint's from the segments and PATH, and where retention deleted some of them
    first it says how many were lost instead of failing."""
    out = tmp_path / 'run'
    args = small_args(out)
    path = out / 'experience.uwx'
    tr = StreamTrainer(args, path, None, publish_every=5, log=lambda m: None)
    probe = ExperienceWriter(tmp_path / 'probe.uwx', P)
    segment = probe.size + 50 * probe.width  # 50 records a file
    probe.close()
    w = ExperienceWriter(path, P, segment_bytes=segment)
    recs = list(stream(P, 3))
    for rec in recs[:120]:
        w.append(rec)
        tr.add_records(batch(rec))
    tr.checkpoint()
    for rec in recs[120:]:
        w.append(rec)
    w.close()
    del tr
    tr2 = StreamTrainer(args, path, None, publish_every=5, log=lambda m: None)
    assert tr2.replayed == 180 and tr2.records == 300  # across 2 segments and PATH

    w = ExperienceWriter(path, P, segment_bytes=segment, keep_segments=1)
    for rec in stream(P, 2, seed=9, run=6):  # 200 more: rotations keep the newest segment
        w.append(rec)
    w.close()
    header, got = read_experience(path)
    assert header['first_record'] > 300
    logs = []
    tr3 = StreamTrainer(args, path, None, publish_every=5, log=logs.append)  # checkpoint: 120
    assert tr3.records == 500 and tr3.replayed == len(got['slot'])
    assert any(f'records 120..{header["first_record"] - 1}' in m and 'lost' in m for m in logs)


def test_stream_trainer_equals_the_update_of_train(tmp_path):
    """Fed the same transitions in the same groups, the stream learner makes the same updates
    as uav-wet train's loop (same buffer sampling, same networks): one MAGRL."""
    from uav_wet.marl.learner import build_learner

    args = small_args(tmp_path / 'a', n_envs=1, learning_starts=50, updates_per_step=1.0,
                      shaping_k=5.0, shaping_gamma=1.0)
    recs = list(stream(P, 1))[:120]
    ref = build_learner(small_args(tmp_path / 'b', n_envs=1, learning_starts=50,
                                   updates_per_step=1.0, shaping_k=5.0, shaping_gamma=1.0))
    credit = 0.0
    for j, rec in enumerate(recs):  # train()'s loop with n_envs = 1 (VecEnv's float32 arrays)
        b = {k: v.astype(np.float32) for k, v in batch(rec).items()}
        a_norm = normalised_action(batch(rec)['action'], P.scenario.max_speed).astype(np.float32)
        phi, phi2 = ref.potential(b['obs'], b['device_xy']), \
            ref.potential(b['next_obs'], b['device_xy'])
        ref.buffer.add(b['obs'], a_norm, ref.shaped(b['reward'], phi, phi2), b['next_obs'],
                       b['z'], b['next_z'], b['terminated'], b['truncated'], b['device_xy'])
        if j + 1 >= args.learning_starts and len(ref.buffer) >= args.batch_size:
            credit += 1.0
            while credit >= 1.0:
                ref.agent.update(ref.buffer.sample(args.batch_size))
                credit -= 1.0
    # Built after the reference ran: both start from torch's seed (the update samples from it).
    tr = StreamTrainer(args, tmp_path / 'a' / 'x.uwx', None, log=lambda m: None)
    for rec in recs:
        tr.add_records(batch(rec))
        tr.work(10)
    assert tr.updates == len(recs) - args.learning_starts + 1
    for k, v in tr.lr.agent.state_dict().items():
        assert torch.equal(v, ref.agent.state_dict()[k]), k


@pytest.mark.parametrize('kw', [{'train_xi2': 1e-6}, {'method': 'magrl-hoe', 'train_xi0': 0.5}])
def test_a_reweighted_training_reward_comes_from_the_model_not_the_worlds(tmp_path, kw):
    """The worlds run the scenario's reward; a run on another one (train_xi0, train_xi2, the
    -hoe methods) learns from the reward a world of its training parameters would have
    published, bit for bit (float64 worlds, as the ROS 2 world runs)."""
    args = small_args(tmp_path / 'a', **kw)
    tr = StreamTrainer(args, tmp_path / 'a' / 'x.uwx', None, log=lambda m: None)
    assert tr.lr.env_params.digest() != P.digest()
    seen = list(stream(P, 1, dtype=np.float64))
    under_training = list(stream(tr.lr.env_params, 1, dtype=np.float64))
    for a, b in zip(seen, under_training):
        np.testing.assert_array_equal(a['action'], b['action'])
        np.testing.assert_array_equal(a['next_obs'], b['next_obs'])
    recs = {k: np.stack([np.asarray(r[k]) for r in seen]) for k in seen[0]}
    want = np.stack([r['reward'] for r in under_training])
    assert not np.array_equal(recs['reward'], want)
    np.testing.assert_array_equal(tr.training_reward(recs), want)
    plain = StreamTrainer(small_args(tmp_path / 'b'), tmp_path / 'b' / 'x.uwx', None,
                          log=lambda m: None)
    assert plain.training_reward(recs) is recs['reward']


def test_bad_settings_refused(tmp_path):
    with pytest.raises(UserError, match='publish_every'):
        StreamTrainer(small_args(tmp_path / 'r'), tmp_path / 'x.uwx', None, publish_every=0)
    with pytest.raises(UserError, match='method'):
        StreamTrainer(small_args(tmp_path / 'r', method='sac'), tmp_path / 'x.uwx', None)
    with pytest.raises(UserError, match='checkpoint_every_s'):
        StreamTrainer(small_args(tmp_path / 'r'), tmp_path / 'x.uwx', None,
                      checkpoint_every_s=0.0)
