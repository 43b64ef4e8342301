# Hard scenario: 4 UAVs must charge 16 IoT devices spread over 800 m x 800 m
# within 60 slots, under preset B of docs/model.md (a heavier UAV with a 1 s slot: hovering costs
# 1371 W, flying at V_max = 20 m/s, its cheapest speed, 938 W; 20 m per slot).
# What makes it hard: time, not energy. A device's nearest neighbour lies ~100 m away (5 slots of
# flight) and each device needs 3-4 slots of overhead charging (2.2 mW*s per slot against the
# 5-8 mW*s missing), so four devices per UAV nearly fill the 60 slots; the order of visits and
# which UAV takes which device decide whether the last devices are reached. The battery reserve
# does not bind (greedy ends every episode above 74000 W*s). With T = 100 instead of 60 greedy
# satisfies every device (median 71 slots): the short horizon is what makes it hard.
# Measured, greedy baseline, 100 episodes, seed 0 (`uav-wet evaluate --params params/hard.yaml
# --policy greedy --episodes 100 --seed 0 --json greedy_hard.json`):
#   all_satisfied_rate 0.24 (some device unsatisfied in 76 % of episodes), h_total_mean 2341.0,
#   hoe_area_mean 9446.3, slots_to_all_satisfied_median 61 (= T + 1), uav_battery_final_min
#   74415.5 W*s, battery_constraint_rate 1.0.
# Every key of docs/model.md, each default with its source. Units: m, m/s, rad, W,
# UAV energy W*s, device energy mW*s. ROS 2 parameter-file format: the same file serves
# `--ros-args --params-file` and `uav_wet.params.load_params`.
/**:
  ros__parameters:
    scenario:
      n_uavs: 4                  # U (as the paper's training stage)
      n_devices: 16              # I (hard: 4 devices per UAV, paper test stage has 1.5)
      n_slots: 60                # T (hard: shorter than the paper's 100)
      area: [800.0, 800.0]       # [W_max, L_max] m (hard: 16x the test stage's area)
      altitude: 5.0              # h_fix m (paper Table I)
      slot_length: 1.0           # theta s (preset B, docs/model.md)
      max_speed: 20.0            # V_max m/s (assumed: just above the 18.3 m/s max-range speed)
    channel:
      tx_power: 1.0              # P_u W (paper Table I)
      ref_gain_db: -3.0          # G_0 dB at 1 m (preset B, docs/model.md)
      pathloss_exp_los: 3.0      # alpha_L (paper Table I)
      pathloss_exp_nlos: 5.0     # alpha_N (paper Table I)
      los_a: 12.08               # a (paper Table I, Al-Hourani dense urban)
      los_b: 0.11                # b (paper Table I)
    harvester:
      sensitivity_dbm: -10.0     # P_sen (paper Table I)
      saturation_dbm: 7.0        # P_sat (paper Table I, +7 dBm)
      # f: DC out = efficiency x RF in at each datapoint, linear in W between (PowerCast
      # P2110B-like curve, construction of Alevizos & Bletsas 2018, paper ref. 24)
      curve_dbm: [-10.0, -9.0, -8.0, -7.0, -6.0, -5.0, -4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0,
                  4.0, 5.0, 6.0, 7.0]
      curve_efficiency: [0.0340, 0.1156, 0.2128, 0.3095, 0.3946, 0.4617, 0.5083, 0.5346, 0.5435,
                         0.5395, 0.5280, 0.5147, 0.5049, 0.5027, 0.5103, 0.5275, 0.5506, 0.5722]
    propulsion:                  # preset B, docs/model.md (a heavier rotary-wing UAV)
      blade_profile_power: 580.65 # P_a W
      induced_power: 790.6715    # P_b W
      tip_speed: 200.0           # V_tip m/s
      induced_velocity: 7.2      # e_0 m/s
      fuselage_drag_ratio: 0.3   # f_0
      rotor_solidity: 0.05       # e_1
      air_density: 1.225         # rho kg/m^3
      rotor_disc_area: 0.79      # A m^2
    energy:
      uav_battery_max: 140000.0  # B_u^max W*s (paper Table I)
      uav_battery_min: 20000.0   # B_u^min W*s (paper Table I)
      device_threshold: 10.0     # B^thr mW*s (paper Table I)
      device_battery_max: 20.0   # B_i^max mW*s (assumed: not given, must be >= B^thr)
      device_initial_range: [2.0, 5.0]  # B_i[0] ~ uniform, mW*s (paper Sec. V)
      expected_energy: 0.0       # E^exp mW*s; 0 means B^thr / T = 0.1 (paper eq. 7)
      initial_hoe: 1.0           # H_i[0] (assumed)
    reward:
      min_separation: 5.0        # d_min m (paper Table I)
      similarity_rho2: 100.0     # varrho^2 m^2 (paper Table I)
      xi0: 0.25                  # paper Table I
      xi1: 1.0                   # paper Table I
      xi2: 1.0e-5                # paper Table I
      use_hoe: true              # false = the MAGRL-HoE benchmark reward (paper eq. 19)
    rules:                       # docs/model.md switches where the paper is ambiguous
      unsatisfied_set: end_of_slot   # I_l[t] = {B_i[t] + E_i^har[t] < B^thr} (paper); start_of_slot
      penalty: team              # r_u1 sums every UAV's flags, as printed; self
      boundary: clip             # a move out of the area is clipped onto the border; stay
      collision_check: after_move    # PEN^0 tested on q[t+1]; before_move
      wet_position: before_move  # radiate from q[t], then fly; after_move
    dynamics:                    # demand that changes, an extension (docs/model.md); off = the paper
      enabled: false             # true: every device consumes energy each slot (params/on_demand.yaml)
      consumption_range: [0.0, 0.0]  # a device's rate ~ U[lo, hi] mW*s per slot, drawn per episode
      burst_probability: 0.0     # chance per device and slot of a burst
      burst_energy: [0.0, 0.0]   # a burst's energy ~ U[lo, hi] mW*s
