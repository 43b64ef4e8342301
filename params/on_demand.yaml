# On-demand scenario (an extension of the paper, docs/model.md "Demand that changes"): 2 UAVs
# keep 6 IoT devices on a 200 m x 200 m field charged for 300 slots of 2 s (a horizon like the
# authors' follow-up work, T = 300) while every device consumes energy: each its own rate, drawn
# per episode in [0.02, 0.12] mW*s per slot and never observed (the UAVs see batteries and HoE
# only), plus bursts (0.5 % of device-slots, 3-8 mW*s each), so a satisfied device falls below
# B^thr = 10 again. The objective is the HoE over the whole episode (HoE area), not the state at T.
# The slot is 2 s (not the paper's 7 s) so that 300 slots fit the UAV battery: at the cheapest
# speed 300 slots take ~76,000 of the 120,000 W*s above B_u^min (`uav-wet bound`). Everything
# else is the paper test stage's (params/paper_test.yaml). One UAV overhead charges 0.86 mW*s
# per slot; the devices' mean demand, ~0.6 mW*s per slot in all, is a third of what 2 UAVs give.
# Every key of docs/model.md, each default with its source. Units: m, m/s, rad, W,
# UAV energy W*s, device energy mW*s. ROS 2 parameter-file format; the ROS 2 world refuses
# dynamics (it runs the static model): evaluate, report, bound, train and bench decide run it.
/**:
  ros__parameters:
    scenario:
      n_uavs: 2                  # U (paper, test stage)
      n_devices: 6               # I (on_demand: 3 per UAV)
      n_slots: 300               # T (on_demand: as the authors' follow-up work)
      area: [200.0, 200.0]       # [W_max, L_max] m (paper, test stage)
      altitude: 5.0              # h_fix m (paper Table I)
      slot_length: 2.0           # theta s (on_demand: 300 slots must fit the battery)
      max_speed: 20.0            # V_max m/s (assumed: just above the 18.3 m/s max-range speed)
    channel:
      tx_power: 1.0              # P_u W (paper Table I)
      ref_gain_db: -10.0         # G_0 dB at 1 m (assumed, docs/model.md: -30 dB never reaches P_sen)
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
    propulsion:                  # Zeng, Xu, Zhang 2019, Table I (the paper's ref. 23)
      blade_profile_power: 79.86 # P_a W
      induced_power: 88.63       # P_b W
      tip_speed: 120.0           # V_tip m/s
      induced_velocity: 4.03     # e_0 m/s
      fuselage_drag_ratio: 0.6   # f_0
      rotor_solidity: 0.05       # e_1
      air_density: 1.225         # rho kg/m^3
      rotor_disc_area: 0.503     # A m^2
    energy:
      uav_battery_max: 140000.0  # B_u^max W*s (paper Table I)
      uav_battery_min: 20000.0   # B_u^min W*s (paper Table I)
      device_threshold: 10.0     # B^thr mW*s (paper Table I)
      device_battery_max: 20.0   # B_i^max mW*s (assumed: not given, must be >= B^thr)
      device_initial_range: [2.0, 5.0]  # B_i[0] ~ uniform, mW*s (paper Sec. V)
      expected_energy: 0.0       # E^exp mW*s; 0 means B^thr / T = 0.033 here (paper eq. 7)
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
      enabled: true              # on_demand: every device consumes energy each slot
      consumption_range: [0.02, 0.12]  # a device's rate ~ U[lo, hi] mW*s per slot, per episode
      burst_probability: 0.005   # chance per device and slot of a burst
      burst_energy: [3.0, 8.0]   # a burst's energy ~ U[lo, hi] mW*s
