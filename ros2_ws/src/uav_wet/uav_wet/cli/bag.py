"""``uav-wet bag``: what a recorded rosbag2 directory holds (``info``) and one recorded episode
as OUT.npz (``to-npz``, the layout of ``uav-wet replay``, so that a bag plots and compares with
the existing tools). See :mod:`uav_wet.records.bag`."""
from __future__ import annotations

import argparse

HELP = 'Recorded runs (uav-wet up --bag): bag info DIR, bag to-npz DIR --out OUT.npz.'


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest='what', required=True, metavar='WHAT')
    i = sub.add_parser('info', help='topics, message counts, duration, UAVs and recorded '
                       'episodes')
    i.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or an .mcap file')
    i.add_argument('--json', default='', metavar='OUT.json', help='also write it as JSON')
    n = sub.add_parser('to-npz', help='one recorded episode as OUT.npz (uav-wet replay layout, '
                       'plus device_xy)')
    add_episode_arguments(n)
    n.add_argument('--out', required=True, help='OUT.npz to write')


def add_episode_arguments(p: argparse.ArgumentParser, bag_flag: bool = False) -> None:
    """How a recorded episode is chosen (also ``uav-wet plot episode --bag``)."""
    if bag_flag:
        p.add_argument('--bag', default='', metavar='DIR',
                       help='plot a recorded episode of this bag instead of evaluating')
    else:
        p.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or an .mcap file')
    p.add_argument('--episode', type=int, default=0,
                   help='which complete recorded episode (0 = the first)')
    p.add_argument('--sim', default=None, metavar='NS',
                   help="simulator namespace ('/' for uav-wet up, /sim0 .. for up --train; "
                   'default: any)')
    if not bag_flag:
        p.add_argument('--params', default='', metavar='P.yaml',
                       help='the parameter file, if the bag lacks world/params (its digest '
                       'must match the recorded one)')


def recorded_episode(args: argparse.Namespace, params_file: str = ''):
    """``(params, record)`` of the episode that ``args`` name."""
    from uav_wet.params import load_params
    from uav_wet.records.bag import episode_record

    sim = None if args.sim is None else ('' if args.sim in ('', '/') else
                                         '/' + args.sim.strip('/'))
    params = load_params(params_file) if params_file else None
    return episode_record(args.bag, args.episode, sim, params)


def run(args: argparse.Namespace) -> int:
    from uav_wet.records.bag import info
    from uav_wet.sim.replay import save_npz_atomic
    from uav_wet.viz.plots import uav_label

    if args.what == 'info':
        data = info(args.bag)
        print(f'{data["file"]}: {data["messages"]} messages, {data["duration_s"]:.1f} s of sim '
              f'time from {data["start_s"]:.1f} s')
        if not data['complete_file']:
            print(f'  the file ends early ({data["problem"]}): a recorder stopped without '
                  'closing it (SIGKILL?); the complete records above were recovered')
        width = max([len(t['name']) for t in data['topics']] + [5])
        for t in data['topics']:
            print(f'  {t["name"]:<{width}}  {t["count"]:>8}  {t["type"]}')
        sims: dict[str, list[str]] = {}
        for u in data['uavs']:  # named as the plots and the live page name them
            sims.setdefault(u['sim'], []).append(uav_label(u['uav'], u['sim']))
        for sim, names in sims.items():
            print(f'  UAVs of sim {sim}: {", ".join(names)}')
        for e in data['episodes']:
            state = 'complete' if e['complete'] else 'incomplete'
            print(f'  episode: sim {e["sim"]} run {e["run"]} episode {e["episode"]}: '
                  f'{e["slots"]} slots, {state}')
        if args.json:
            from uav_wet.fileio import save_json
            save_json(args.json, data)
        return 0
    params, record = recorded_episode(args, args.params)
    save_npz_atomic(args.out, record)
    print(f'{args.out}: {params.scenario.n_slots} slots, H_total {float(record["h_total"]):.2f}, '
          f'satisfied {int(record["satisfied"].sum())}/{record["satisfied"].size}')
    return 0

