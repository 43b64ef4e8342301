"""The slot arithmetic of the policies (uav_wet.sim.slots) is the model's: its predictions equal
what Model.step does, bit for bit, and its constants are docs/model.md's check numbers."""
import numpy as np
import pytest

from uav_wet.params import Params
from uav_wet.sim import InitialCondition, Model
from uav_wet.sim.slots import border_distance, SlotFacts, stop_speed

PRESET_A = Params().replace(scenario={'n_uavs': 2, 'n_devices': 3, 'area': [200.0, 200.0]})
PRESET_B = PRESET_A.replace(scenario={'slot_length': 1.0}, channel={'ref_gain_db': -3.0},
                            propulsion={'blade_profile_power': 580.65,
                                        'induced_power': 790.6715, 'tip_speed': 200.0,
                                        'induced_velocity': 7.2, 'fuselage_drag_ratio': 0.3,
                                        'rotor_disc_area': 0.79})


def test_constants_are_the_model_check_numbers():
    f = SlotFacts.of(PRESET_A)
    assert f.loiter_speed == pytest.approx(10.21, abs=0.01)
    assert f.loiter_power == pytest.approx(126.0, abs=0.05)
    assert f.hover_power == pytest.approx(168.49, abs=0.01)
    assert f.charge_per_slot == pytest.approx(3.01, abs=0.005)
    assert f.charging_radius == pytest.approx(6.62, abs=0.005)
    assert f.max_step == 140.0
    assert SlotFacts.of(PRESET_B).loiter_speed == PRESET_B.scenario.max_speed  # beyond V_max


@pytest.mark.parametrize('params', [PRESET_A, PRESET_B], ids=['preset_a', 'preset_b'])
def test_predictions_equal_a_model_step(params):
    """Energy used and energy harvested as Model.step computes them, for random positions,
    speeds and WET decisions (float64; headings that keep the UAVs inside the area)."""
    rng = np.random.default_rng(3)
    n, u, i = 64, 2, 3
    model = Model(params, np.float64)
    facts = SlotFacts.of(params)
    uav = rng.uniform(60.0, 140.0, (n, u, 2))
    dev = uav[:, :1, :] + rng.uniform(-9.0, 9.0, (n, i, 2))  # some within the disc
    state = model.initial_state(InitialCondition(uav, dev, rng.uniform(2.0, 5.0, (n, i))))
    speed = rng.uniform(0.0, params.scenario.max_speed, (n, u))
    heading = rng.uniform(-np.pi, np.pi, (n, u))
    wet = rng.integers(0, 2, (n, u)).astype(np.float64)
    speed = np.minimum(speed, border_distance(uav, heading, params.scenario.area) /
                       params.scenario.slot_length)
    nxt, res = model.step(state, np.stack([speed, heading, 2.0 * wet - 1.0], axis=-1))
    np.testing.assert_array_equal(nxt.uav_battery,
                                  np.maximum(state.uav_battery - facts.energy(speed, wet), 0.0))
    np.testing.assert_array_equal(res.harvested, facts.harvest(uav, dev, wet))
    # WET is useful iff the UAV alone makes some unsatisfied device harvest (F > 0 from P_sen).
    unsat = rng.random((n, i)) < 0.7
    alone = np.stack([((facts.harvest(uav[:, [k]], dev, np.ones((n, 1))) > 0) & unsat).any(1)
                      for k in range(u)], axis=1)
    np.testing.assert_array_equal(facts.wet_useful(uav, dev, unsat), alone)
    assert 0 < alone.sum() < alone.size


def test_flight_and_charge_slots():
    f = SlotFacts.of(PRESET_A)
    np.testing.assert_array_equal(f.flight_slots(np.array([0.0, 1.0, 140.0, 140.5, 290.0])),
                                  [0, 1, 1, 2, 3])
    np.testing.assert_array_equal(f.charge_slots(np.array([0.1, 3.0, 3.02, 7.5])),
                                  [1, 1, 2, 3])
    np.testing.assert_array_equal(stop_speed(np.array([0.0, 70.0, 500.0]), 20.0, 7.0),
                                  [0.0, 10.0, 20.0])


def test_border_distance():
    xy = np.array([[10.0, 50.0], [10.0, 50.0], [10.0, 50.0]])
    d = border_distance(xy, np.array([0.0, np.pi, np.pi / 2]), (100.0, 100.0))
    np.testing.assert_allclose(d, [90.0, 10.0, 50.0])
    assert border_distance(xy[:1], np.array([np.pi]), (100.0, 100.0), margin=20.0)[0] == 0.0
