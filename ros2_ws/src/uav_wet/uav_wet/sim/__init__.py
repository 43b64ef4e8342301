"""The system model and its simulators (no ROS, no learning)."""
from uav_wet.params import load_params, Params
from uav_wet.sim.model import initial_condition, InitialCondition, Model, ObsLayout, State
from uav_wet.sim.vec_env import VecEnv


def parallel_env(params: Params, **kwargs):
    """A single-environment PettingZoo ``ParallelEnv`` (imported lazily: pettingzoo is optional
    for the core)."""
    from uav_wet.sim.pz_env import UavWetParallelEnv
    return UavWetParallelEnv(params, **kwargs)


__all__ = ['InitialCondition', 'Model', 'ObsLayout', 'Params', 'State', 'VecEnv',
           'initial_condition', 'load_params', 'parallel_env']
