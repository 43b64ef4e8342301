"""`uav-wet bench sim --json` runs and reports its figures (smoke test; speed not asserted)."""
import json
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]


def test_bench_sim_json():
    out = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'bench', 'sim', '--json',
                          '--seconds', '0.05', '--n-envs', '1', '8', '--loop-envs', '2'],
                         check=True, capture_output=True, text=True).stdout
    r = json.loads(out)
    assert set(r['vec_env']) == {'1', '8'}
    assert all(v['env_steps_per_s'] > 0 for v in r['vec_env'].values())
    assert r['loop']['envs'] == 2 and r['speedup_vs_loop']['8'] > 0
    assert r['machine']['cpus'] >= 1


def test_bench_rejects_bad_arguments():
    p = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'bench', 'sim', '--seconds', '0'],
                       capture_output=True, text=True)
    assert p.returncode == 2 and 'seconds' in p.stderr and 'Traceback' not in p.stderr


def test_bench_choice_json():
    import json
    out = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'bench', 'choice', '--json',
                          '--seconds', '0.05'], capture_output=True, text=True, check=True)
    data = json.loads(out.stdout)
    assert data['magrl_updates_per_s'] > 0 and data['magrl-g_updates_per_s'] > 0


def test_bench_decide_times_every_uavs_decision_of_a_learned_actor_and_a_baseline():
    """bench decide: a choice actor is timed per UAV (U decisions a slot), a baseline per joint
    decision (one a slot), over whole episodes; an unusable policy is one line, no nodes."""
    base = [sys.executable, '-m', 'uav_wet.cli', 'bench', 'decide', '--json', '--seconds',
            '0.01', '--episodes', '1', '--params', str(ROOT / 'params' / 'paper_test.yaml')]
    learned = json.loads(subprocess.run(base + ['--policy', str(ROOT / 'policies' / 'paper_test')],
                                        capture_output=True, text=True, check=True).stdout)
    assert learned['decisions'] == 2 * 100 and learned['episodes'] == 1
    assert 0 < learned['ms_median'] <= learned['ms_p95'] <= learned['ms_max']
    assert 'act_one' in learned['decision']
    planner = json.loads(subprocess.run(base + ['--param', 'scenario.n_uavs=3'],
                                        capture_output=True, text=True, check=True).stdout)
    assert planner['policy'] == 'planner' and planner['decisions'] == 100
    assert planner['n_uavs'] == 3 and planner['param'] == ['scenario.n_uavs=3']
    p = subprocess.run(base + ['--policy', 'no_such_policy'], capture_output=True, text=True)
    assert p.returncode == 2 and 'no_such_policy' in p.stderr and 'Traceback' not in p.stderr


def test_bench_ros_rejects_an_unusable_policy_before_starting_nodes(tmp_path):
    p = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'bench', 'ros', '--policy',
                        str(tmp_path / 'no_such_policy')], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and 'no_such_policy' in p.stderr and 'Traceback' not in p.stderr


def test_cpu_per_slot_from_the_processes_own_counters():
    """bench ros|distributed: cpu_ms_per_slot from /proc/<pid>/stat, summed and by process."""
    import os
    import time

    from uav_wet_ros.bench.system import cpu_per_slot, cpu_seconds

    before = cpu_seconds(os.getpid())
    t0 = time.process_time()
    while time.process_time() - t0 < 0.3:  # burn 0.3 s of CPU
        pass
    assert cpu_seconds(os.getpid()) - before >= 0.25
    assert cpu_seconds(2**22 + 7) is None  # above pid_max: no such process
    total, by = cpu_per_slot({'world': 1.0, 'uav0': 2.0}, {'world': 1.5, 'uav0': 2.1}, 100)
    assert total == 6.0 and by == {'world': 5.0, 'uav0': 1.0}
    total, by = cpu_per_slot({'world': 1.0, 'uav0': None}, {'world': 1.5, 'uav0': 2.0}, 100)
    assert total is None and by['uav0'] is None  # a process that was not there throughout
