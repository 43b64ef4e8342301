"""Copy a training run's best/ actor into policies/DEST with a README: recipe, command, seed,
training time, and the evaluation on seeds 0-99 against the planner and greedy (uav-wet report).

Usage (from the repository root):
    .venv/bin/python scripts/ship_policy.py RUN_DIR DEST PARAMS [EXTRA_README_TEXT]
"""
import csv
import json
from pathlib import Path
import re
import shutil
import subprocess
import sys

REPO = Path(__file__).resolve().parents[1]


def _rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def main(argv: list[str]) -> None:
    if len(argv) < 3:
        raise SystemExit(__doc__)
    run, dest, params = Path(argv[0]), argv[1], argv[2]
    extra = argv[3] if len(argv) > 3 else ''
    cfg = json.loads((run / 'best' / 'policy.json').read_text())
    run_cfg = json.loads((run / 'config.json').read_text())
    out = REPO / 'policies' / dest
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    for name in ('actor.safetensors', 'policy.json'):
        shutil.copy(run / 'best' / name, out / name)
    last = _rows(run / 'progress.csv')[-1]
    imitation = _rows(run / 'imitation.csv')
    when = (f"RL iteration {cfg['iterations']} ({cfg['episodes']} RL episodes, "
            f"{cfg['updates']} updates)")
    if cfg['iterations'] == 0 and imitation:
        done = [r for r in imitation if float(r['time_s']) <= cfg['training_time_s'] + 1]
        when = f"DAgger round {done[-1]['round'] if done else '?'} of {len(imitation)}, before RL"
    elif imitation:
        when += f', after {len(imitation)} DAgger rounds'
    report = subprocess.run(
        [str(REPO / '.venv/bin/uav-wet'), 'report', '--params', params, '--policy',
         f'this=policies/{dest}', '--policy', 'planner', '--policy', 'greedy',
         '--episodes', '100', '--seed', '0'],
        cwd=REPO, capture_output=True, text=True, check=True).stdout
    table = '\n'.join(line for line in report.splitlines() if line.startswith('|'))
    command = re.sub(r'\S*/runs/', 'runs/', run_cfg['command'])
    command = re.sub(r'\S*/uav-wet ', 'uav-wet ', command)
    kind = cfg['actor'].get('kind', 'mlp')
    text = f"""# policies/{dest}: {cfg['method']} actor ({kind}) for `{params}`

Loads with `uav-wet evaluate --params {params} --policy policies/{dest}`, the ROS 2 `uav_agent`
(`policy:=policies/{dest}`) and `uav-wet up --policy policies/{dest}`{extra}.

* Recipe `{cfg['recipe']}` (`recipes/{cfg['recipe']}.yaml`), method `{cfg['method']}`,
  seed {cfg['seed']}.
* Command (from the repository root, one core):
  `{command}`
* These files are the run's `best/` actor: the best periodic evaluation on the training-time
  evaluation seeds {cfg['eval_seeds'][0]}-{cfg['eval_seeds'][1]} (every device and battery
  constraint met, then the least HoE area), written at {when}, {cfg['training_time_s']:.0f} s
  into training. The whole run: {len(imitation)} DAgger rounds, {last['episodes']} RL episodes,
  {last['updates']} updates, {float(last['time_s']):.0f} s on one core of the 2-core
  development machine while another run shared it.
* Deviations from the paper: every setting of the recipe (its description says which);
  `policy.json` records all of them under `hyperparameters`.

`uav-wet report --params {params} --policy this=policies/{dest} --policy planner
--policy greedy --episodes 100 --seed 0` (seeds 0-99, never used in training):

{table}
"""
    (out / 'README.md').write_text(text)
    print(text)


if __name__ == '__main__':
    main(sys.argv[1:])
