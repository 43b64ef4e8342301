"""Sweeps: many ``uav-wet train`` runs (methods x seeds x scenarios x a grid of
settings) as Ray Tune trials, in one sweep folder, resumable.

A sweep is a YAML file (``sweeps/fig2.yaml``) or the same keys as flags::

    description: what it is for
    params: params/paper_train.yaml        # or a list of scenario files
    methods: [magrl, magrl-hoe, magrl-g, magrl-hoe-g]
    seeds: 0-2                              # or a list
    recipe: choice_rl                       # a recipe of uav-wet train (recipes/NAME.yaml)
    set: {episodes: 400}                    # settings of every trial (uav-wet train --set)
    grid: {width: [64, 128]}                # optional: every combination is its own trial
    variants:                               # optional: named setting sets (an ablation table)
      full: {}
      no_dagger: {dagger_iterations: 0, actor_warmup: 0}
      pure_rl: {recipe: choice_rl}
    early_stop: {metric: eval_all_satisfied_rate, mode: max, grace: 2}   # optional ASHA

Each trial is one run folder ``OUT/<scenario>_<method>[_<variant>]_s<seed>[_<key><value>...]``
with the
layout and ``progress.csv`` of ``uav-wet train`` (so ``plot curves`` and ``report`` read it),
and ``trial.json`` once it has finished. Started again with the same sweep and ``--out``, a sweep
runs only the trials without ``trial.json``, each from its own checkpoint (``train --resume`` is
bit-exact). Locally it starts a private Ray on 127.0.0.1 (every server bound to loopback) with
one trial per CPU; ``--address`` joins a running Ray cluster instead.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import itertools
import json
import logging
import os
from pathlib import Path
import time
from typing import Any

import yaml

from uav_wet.errors import UserError
from uav_wet.paths import REPO

SWEEP_FILE = 'sweep.yaml'  # the resolved sweep, in the sweep folder
TRIAL_FILE = 'trial.json'  # in a trial's run folder once it has finished
KEYS = ('description', 'params', 'methods', 'seeds', 'recipe', 'set', 'grid', 'variants',
        'early_stop')
EARLY_STOP_KEYS = ('metric', 'mode', 'grace', 'max_t', 'reduction_factor')
OWNED = ('params', 'method', 'seed', 'out', 'resume')  # settings the sweep gives each trial


def seed_list(value: Any, where: str) -> list[int]:
    """Seeds from ``0-2``, ``0,3,5``, an int or a list."""
    if isinstance(value, bool):
        raise UserError(f'{where}: {value!r} is not a seed list (e.g. 0-2 or [0, 1, 2])')
    if isinstance(value, int):
        return [value]
    if isinstance(value, (list, tuple)):
        out = []
        for v in value:
            out += seed_list(v, where)
        return out
    text = str(value).strip()
    try:
        out = []
        for part in text.split(','):
            a, sep, b = part.strip().partition('-')
            out += list(range(int(a), int(b) + 1)) if sep else [int(a)]
    except ValueError:
        raise UserError(f'{where}: {value!r} is not a seed list (e.g. 0-2, 0,3,5)') from None
    if not out or min(out) < 0:
        raise UserError(f'{where}: {value!r} gives no seed (seeds are >= 0)')
    return out


@dataclass
class Trial:
    name: str  # the run folder's name in the sweep folder
    group: str  # what plot curves and report --sweep group by: method (+ scenario, variant, grid)
    recipe: str  # the recipe under its settings ('' for none)
    settings: dict[str, Any]  # Args fields of this trial over the recipe


@dataclass
class Sweep:
    description: str = ''
    params: list[str] = field(default_factory=list)
    methods: list[str] = field(default_factory=lambda: ['magrl'])
    seeds: list[int] = field(default_factory=lambda: [0])
    recipe: str = ''
    set: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    variants: dict[str, dict[str, Any]] = field(default_factory=dict)
    early_stop: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, raw: dict[str, Any], where: str) -> Sweep:
        from uav_wet.marl.settings import convert, METHODS

        unknown = sorted(set(raw) - set(KEYS))
        if unknown:
            raise UserError(f'{where}: unknown key(s) {", ".join(unknown)}; allowed: '
                            f'{", ".join(KEYS)}')
        sw = cls(description=str(raw.get('description', '') or ''))
        params = raw.get('params') or []
        sw.params = [str(p) for p in (params if isinstance(params, list) else [params])]
        if not sw.params:
            raise UserError(f'{where}: no params (scenario file) given')
        for p in sw.params:
            if not _resolve(p).is_file():
                raise UserError(f'{where}: scenario file {p} does not exist')
        methods = raw.get('methods', ['magrl'])
        if isinstance(methods, str):
            methods = [m.strip() for m in methods.split(',') if m.strip()]
        bad = [m for m in methods if m not in METHODS]
        if bad or not methods:
            raise UserError(f'{where}: method(s) {bad or methods} not allowed; allowed: '
                            f'{", ".join(METHODS)}')
        sw.methods = list(methods)
        sw.seeds = seed_list(raw.get('seeds', [0]), f'{where}: seeds')
        sw.recipe = str(raw.get('recipe', '') or '')
        sets = raw.get('set') or {}
        grid = raw.get('grid') or {}
        if not isinstance(sets, dict) or not isinstance(grid, dict):
            raise UserError(f'{where}: set and grid are mappings of uav-wet train settings')
        for k in (*OWNED, 'recipe'):
            if k in sets or k in grid:
                raise UserError(f'{where}: {k} is set by the sweep itself, not in set/grid')
        sw.set = {k: convert(k, v, f'{where}: set.{k}') for k, v in sets.items()}
        for k, values in grid.items():
            if not isinstance(values, list) or not values:
                raise UserError(f'{where}: grid.{k} must be a non-empty list of values')
            sw.grid[k] = [convert(k, v, f'{where}: grid.{k}') for v in values]
        variants = raw.get('variants') or {}
        if not isinstance(variants, dict) or not all(isinstance(v, dict) or v is None
                                                     for v in variants.values()):
            raise UserError(f'{where}: variants maps names to mappings of settings')
        for name, vs in variants.items():
            vs = dict(vs or {})
            recipe = str(vs.pop('recipe', '') or '')
            for k in OWNED:
                if k in vs:
                    raise UserError(f'{where}: {k} is set by the sweep itself, not in variants')
            sw.variants[str(name)] = {**({'recipe': recipe} if recipe else {}),
                                      **{k: convert(k, v, f'{where}: variants.{name}.{k}')
                                         for k, v in vs.items()}}
        es = raw.get('early_stop') or {}
        if es:
            bad = sorted(set(es) - set(EARLY_STOP_KEYS))
            if bad or es.get('mode', 'max') not in ('max', 'min') or 'metric' not in es:
                raise UserError(f'{where}: early_stop needs metric (a progress.csv column) and '
                                f'takes {", ".join(EARLY_STOP_KEYS)}; mode is max or min')
        sw.early_stop = dict(es)
        sw.trials()  # every trial's settings are valid before anything runs
        return sw

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in KEYS}

    def trials(self) -> list[Trial]:
        from uav_wet.marl.settings import args_with

        out = []
        combos = [dict(zip(self.grid, vals)) for vals in itertools.product(*self.grid.values())]
        variants = self.variants or {'': {}}
        for params, method, (variant, vs), seed, combo in itertools.product(
                self.params, self.methods, variants.items(), self.seeds, combos):
            stem = Path(params).stem
            vs = dict(vs)
            recipe = vs.pop('recipe', self.recipe)
            extra = ''.join(f'_{k}{v}' for k, v in combo.items())
            group = ' '.join(x for x in (method, stem if len(self.params) > 1 else '', variant,
                                         extra.replace('_', ' ').strip()) if x)
            settings = {**self.set, **vs, **combo, 'params': str(_resolve(params)),
                        'method': method, 'seed': seed}
            args_with(recipe or None, **settings)  # a clear error for a bad setting
            name = f'{stem}_{method}' + (f'_{variant}' if variant else '') + f'_s{seed}{extra}'
            out.append(Trial(name, group, recipe, settings))
        names = [t.name for t in out]
        if len(set(names)) != len(names):
            raise UserError('two trials of the sweep have the same name; give distinct seeds, '
                            'methods or grid values')
        return out


def _resolve(path: str) -> Path:
    """A path as given, else relative to the repository (the shipped sweep files)."""
    p = Path(path)
    return p.resolve() if p.exists() or p.is_absolute() else (REPO / p).resolve()


def load_sweep(path: str) -> dict[str, Any]:
    file = _resolve(path)
    try:
        raw = yaml.safe_load(file.read_text())
    except OSError as e:
        raise UserError(f'sweep file {path}: {e.strerror}') from None
    except yaml.YAMLError as e:
        raise UserError(f'sweep file {path} is not valid YAML: {e}') from None
    if not isinstance(raw, dict):
        raise UserError(f'sweep file {path}: expected a mapping of {", ".join(KEYS)}')
    return raw


def trial_status(out: Path, trial: Trial) -> str:
    """``done``, ``stopped_early`` (by the scheduler), ``partial`` (a checkpoint to resume) or
    ``new``."""
    folder = out / trial.name
    try:
        return json.loads((folder / TRIAL_FILE).read_text())['status']
    except (OSError, ValueError, KeyError):
        return 'partial' if (folder / 'checkpoint.pt').exists() else 'new'


def sweep_runs(folder: str | Path) -> list[tuple[str, Path]]:
    """(group, run folder) of every trial of a sweep folder that has a ``progress.csv``."""
    folder = Path(folder)
    try:
        raw = yaml.safe_load((folder / SWEEP_FILE).read_text())
    except (OSError, yaml.YAMLError):
        raise UserError(f'{folder} is no sweep folder (no readable {SWEEP_FILE}; made by '
                        'uav-wet sweep --out)') from None
    sw = Sweep.from_dict(raw, str(folder / SWEEP_FILE))
    runs = [(t.group, folder / t.name) for t in sw.trials()
            if (folder / t.name / 'progress.csv').exists()]
    if not runs:
        raise UserError(f'{folder}: no trial has started yet')
    return runs


# -- running --------------------------------------------------------------------------------------
def run_trial(config: dict[str, Any]) -> None:
    """One Ray Tune trial: ``uav-wet train`` of the trial's settings into its run folder
    (resumed from its checkpoint when it has one), each progress row reported to Tune."""
    from ray import tune

    from uav_wet.fileio import write_json
    from uav_wet.marl.settings import args_with
    from uav_wet.marl.train import train

    config = config['trial']
    out = Path(config['out'])
    args = args_with(config['recipe'] or None, **{
        **config['settings'], 'out': str(out), 'resume': (out / 'checkpoint.pt').exists(),
        'progress': False})
    summary = train(args, command=config['command'],
                    on_row=lambda row: tune.report({k: v for k, v in row.items()
                                                    if isinstance(v, (int, float))}))
    write_json(out / TRIAL_FILE, {'status': 'done', 'summary': summary, **where_it_ran()})


def where_it_ran() -> dict[str, str]:
    """The host name and Ray node address of the process (a trial's, on a cluster node)."""
    import socket

    import ray
    return {'host': socket.gethostname(), 'node_ip': ray.util.get_node_ip_address()}


def start_ray(address: str, cpus: int | None) -> None:
    """A private Ray on 127.0.0.1 (every server on loopback: Ray binds its servers to the node
    address, which it otherwise takes from the network), or the cluster at ``address``."""
    os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
    os.environ['RAY_CHDIR_TO_TRIAL_DIR'] = '0'
    if not address:
        # Ray's switch for a single-machine Ray: the node address is the loopback one.
        os.environ['RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER'] = '0'
    import ray
    kwargs: dict[str, Any] = {'include_dashboard': False, 'log_to_driver': False,
                              'configure_logging': False}
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=cpus or os.cpu_count(), **kwargs)  # GPUs: detected by Ray


def run_sweep(sw: Sweep, out: str | Path, *, address: str = '', cpus: int = 0,
              gpu_per_trial: float = 0.0, dry_run: bool = False, command: str = '') -> int:
    """Run the unfinished trials of ``sw`` in the sweep folder ``out`` (a folder holding another
    sweep is refused), printing a line per finished trial; 0 once every trial has finished.
    ``gpu_per_trial`` > 0 gives each trial that share of a GPU (``set: {device: cuda}``)."""
    out = Path(out).resolve()
    saved = out / SWEEP_FILE
    if saved.exists():
        before = yaml.safe_load(saved.read_text()) or {}
        mine = sw.to_dict()
        before.pop('description', None)  # words only: a sweep is what it runs
        mine.pop('description', None)
        if before != mine:
            raise UserError(f'{out} holds another sweep ({saved} differs from this one); '
                            'restart it with the same sweep, or choose another --out')
    trials = sw.trials()
    status = {t.name: trial_status(out, t) for t in trials}
    todo = [t for t in trials if status[t.name] in ('new', 'partial')]
    print(f'uav-wet sweep: {len(trials)} trials in {out}: {len(trials) - len(todo)} finished, '
          f'{sum(status[t.name] == "partial" for t in todo)} to resume, '
          f'{sum(status[t.name] == "new" for t in todo)} to start', flush=True)
    if dry_run:
        for t in trials:
            print(f'  {status[t.name]:13s} {t.name}')
        return 0
    out.mkdir(parents=True, exist_ok=True)
    saved.write_text(yaml.safe_dump(sw.to_dict(), sort_keys=False))
    failed: dict[str, str] = {}
    t0 = time.perf_counter()
    if todo:
        failed = {k: v for k, v in fit(sw, todo, out, address, cpus, gpu_per_trial, command,
                                       done=len(trials) - len(todo), total=len(trials)).items()
                  if v}
    for name, err in failed.items():
        print(f'uav-wet sweep: trial {name} failed: {err}', flush=True)
    left = [t.name for t in trials if trial_status(out, t) in ('new', 'partial')]
    print(f'uav-wet sweep: {len(trials) - len(left)} of {len(trials)} trials finished'
          + (f' ({len(todo) - len(left)} in this run, {time.perf_counter() - t0:.0f} s)'
             if todo else '')
          + (f'; unfinished: {", ".join(left)} (run the same command again)' if left else ''),
          flush=True)
    return 1 if failed or left else 0


class _SweepHints(logging.Filter):
    """Ray Tune's own hints on an interrupted run name its Python API (``Tuner.restore``); a
    sweep continues with its own command, which :func:`run_sweep` prints instead."""

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        return 'Tuner.restore' not in text and 'Stop signal received' not in text


def fit(sw: Sweep, todo: list[Trial], out: Path, address: str, cpus: int, gpus: float,
        command: str, done: int, total: int) -> dict[str, str]:
    """Run ``todo`` on Ray Tune; the error of each trial that failed ('' for the others). A
    line per trial that finishes (``done`` of ``total`` had finished before)."""
    start_ray(address, cpus or None)
    import ray
    from ray import tune

    logging.getLogger('ray.tune.tune').addFilter(_SweepHints())

    from uav_wet.fileio import write_json

    configs = [{'name': t.name, 'out': str(out / t.name), 'recipe': t.recipe,
                'settings': t.settings, 'command': command} for t in todo]
    scheduler, callbacks = None, []
    if sw.early_stop:
        from ray.tune.schedulers import ASHAScheduler
        es = sw.early_stop
        scheduler = ASHAScheduler(time_attr='iteration', metric=es['metric'],
                                  mode=es.get('mode', 'max'), grace_period=int(es.get('grace', 1)),
                                  max_t=int(es.get('max_t', 10**9)),
                                  reduction_factor=float(es.get('reduction_factor', 4)))

        class StoppedEarly(tune.Callback):
            """A trial that completes without its trial.json was stopped by the scheduler
            (an interrupted sweep completes no trial)."""

            def on_trial_complete(self, iteration, trials, trial, **info):
                folder = out / trial.config['trial']['name']
                if not (folder / TRIAL_FILE).exists():
                    write_json(folder / TRIAL_FILE, {'status': 'stopped_early',
                                                     'metrics': dict(trial.last_result or {})})
        callbacks.append(StoppedEarly())

    class Progress(tune.Callback):
        """One line per trial that ends, with the sweep's count of finished trials."""

        def __init__(self) -> None:
            self.done = done

        def on_trial_complete(self, iteration, trials, trial, **info):
            self.done += 1
            name = trial.config['trial']['name']
            print(f'uav-wet sweep: trial {name} finished ({self.done} of {total})', flush=True)

        def on_trial_error(self, iteration, trials, trial, **info):
            print(f'uav-wet sweep: trial {trial.config["trial"]["name"]} failed', flush=True)
    callbacks.append(Progress())
    tuner = tune.Tuner(
        tune.with_resources(run_trial, {'cpu': 1, 'gpu': gpus}),
        param_space={'trial': tune.grid_search(configs)},
        tune_config=tune.TuneConfig(scheduler=scheduler,
                                    trial_dirname_creator=lambda tr: tr.config['trial']['name']),
        run_config=tune.RunConfig(name=f'tune-{time.strftime("%Y%m%d-%H%M%S")}',
                                  storage_path=str(out / '_ray'), verbose=0,
                                  callbacks=callbacks))
    errors: dict[str, str] = {}
    try:
        for res in tuner.fit():  # Ctrl-C: Tune ends the trials and returns
            if res.config and res.error is not None:
                errors[res.config['trial']['name']] = str(res.error).strip().splitlines()[-1]
    except KeyboardInterrupt:  # a second Ctrl-C
        print('uav-wet sweep: interrupted', flush=True)
    finally:
        ray.shutdown()
    return errors
