# Porto Alegre test line (paper 001): ROS 2 params YAML for the Aeromovel twin's nodes.
# SI units (see aeromovel_twin/model/params.py for every key; docs/model-notes.md (Aeromovel) for the
# values the paper does not give and the calibration). Floats are written as floats (rclpy types).
# test/test_aeromovel_model_params.py checks this file against the dataclass defaults.
#
# The line geometry has ONE source: the `/**:` section (every node of the graph reads it, as ROS 2
# params files allow). The plant, the sensors (the balise reader), the trip sequencer, the
# controllers, the ATP and the run summary all declare `line.*` (aeromovel_twin/model/params.py
# LineParams). To run another line, change it here or in your own params file with a `/**:` section
# (`pneumatic-twins run aeromovel --params my_line.yaml`, or `--ros-args --params-file` under ROS 2),
# or for one key `--set '/**.line.ppu_m=500.0'`; `--set aeromovel_plant.line.ppu_m=...` changes the
# plant's line only (the sequencer and the summary would keep this one).
/**:
  ros__parameters:
    line:
      gasometro_m: 0.0
      fazenda_m: 655.0
      pipe_end_gasometro_m: -4.25
      pipe_end_fazenda_m: 953.75
      va1_m: -4.25
      va2_m: 835.75
      ppu_m: 490.75
      junction_band_m: 2.0
      maintenance_m: 30.0
      maintenance_volume_m3: 88.0
      ramp_start_m: 140.0
      ramp_end_m: 163.0
      ramp_slope_deg: 3.0
      gasometro_height_m: 6.5
      main_line_height_m: 5.5
      curve_start_m: 250.0
      curve_end_m: 400.0
      curve_radius_m: 156.0
      transition_m: 4.0
      # seals along the line (aeromovel_twin/model/seals.py): knots [m] and the factors on the seal
      # friction and the leak areas there, linear between (one knot: flat, the paper's seals)
      seal_positions_m: [0.0]
      seal_friction_factor: [1.0]
      seal_leak_factor: [1.0]
      # balises (transponders) at known positions [m]: the position fix of the controllers
      # (aeromovel_twin/control/position_fix.py), two on each station approach, 150 m and 30 m
      # before the station
      balise_positions_m: [30.0, 150.0, 505.0, 625.0]
aeromovel_plant:
  ros__parameters:
    tick_s: 0.05
    # command watchdog (aeromovel_twin/model/watchdog.py): a command topic silent for longer than
    # command_timeout_s [s] (0 = off) latches the safe state (Vp1 closed, valve ahead open, brake at
    # safe_brake_pressure_pa [Pa]); /aeromovel/plant/rearm (Bool True) clears it
    command_timeout_s: 0.5
    safe_brake_pressure_pa: 9400000.0
    safe_vent_speed_mps: 0.5
    vehicle:
      mass_kg: 10922.0
      piston_area_m2: 0.98
      frontal_area_m2: 0.98
      drag_coefficient: 0.2
      wind_speed_mps: 0.0
      seal_coulomb_gf_n: 476.0
      seal_coulomb_fg_n: 476.0
      seal_viscous_nspm: 10.0
      stiction_speed_mps: 0.0001
      wheel_radius_m: 0.25
      wheel_inertia_kgm2: 10.4
      wheel_viscous_nmspr: 0.005
      n_wheels: 8
      buffer_length_m: 2.0
      buffer_stiffness_npm: 200000.0
      buffer_damping_nspm: 100000.0
    adhesion:
      friction_coefficient: 0.025
      shear_modulus_pa: 82700000000.0
      half_axis_a_m: 0.0028
      half_axis_b_m: 0.0017
      kalker_c11: 4.853
      slip_speed_reg_mps: 1.0
      falling_friction_ratio: 1.0         # Polach's falling friction A (1 = the paper's constant mu)
      falling_friction_decay_spm: 0.0     # and its B [s/m]; docs/model-notes.md
    brake:
      disc_coulomb_coefficient: 0.4
      disc_viscous_coefficient_spr: 0.003
      piston_area_m2: 0.0002
      calliper_radius_m: 0.115
      max_pressure_pa: 9400000.0
      stiction_speed_radps: 0.002
    chambers:
      pipe_area_m2: 1.0
      friction_factor: 0.015
      hydraulic_diameter_m: 1.13
      min_length_m: 1.0
    ppu:
      outlet_volume_m3: 4.0
      inlet_volume_m3: 4.0
      distribution_volume_m3: 8.0
    blower:
      mass_flow_max_kgps: 29.3
      pressure_max_pa: 24000.0
      omega_max_radps: 186.4
      reference_density_kgpm3: 1.2
      efficiency: 0.75
    valves:
      vp_k_qm: 0.93
      va_k_qm: 0.93
      ppu_k_qm: 0.93
      junction_k_qm: 0.93
      regularisation_pa: 10.0
    leakage:
      piston_leak_area_m2: 0.005
      seal_gap_m: 3.0e-05
      discharge_coefficient: 0.6
      regularisation: 1.0e-05
    # actuator dynamics (aeromovel_twin/model/actuators.py; docs/model-notes.md Aeromovel §13): the
    # commands are set-points; enabled 0 = the paper's ideal actuators
    actuators:
      enabled: 1
      vp_stroke_time_s: 3.0          # Vp1, Vp2 full stroke at the positioner's rate limit [s]
      va_stroke_time_s: 3.0          # Va1, Va2 [s]
      ppu_stroke_time_s: 3.0         # the PPU's four flow-directional valves [s]
      valve_lag_s: 0.2               # positioner + actuator lag below the rate limit [s]
      valve_deadband: 0.005          # positioner deadband, half-width [fraction of stroke]
      valve_transition: 0.001        # width of the smoothed deadband edges and end stops [-]
      blower_inertia_kgm2: 500.0     # impeller + motor rotor [kg m^2]
      blower_ramp_s: 40.0            # drive acceleration ramp 0 -> omega_max [s]
      blower_speed_lag_s: 0.5        # drive speed loop [s]
      blower_torque_max_nm: 3200.0   # drive torque limit [N m]
      blower_power_max_w: 400000.0   # motor power limit [W]
      brake_rise_time_s: 0.6         # brake pressure 0 -> max_pressure_pa at the rate limit [s]
      brake_lag_s: 0.1               # brake cylinder lag [s]
      # valve positions at t = 0: Vp1, Vp2, Va1, Va2, PPU valves 1-4 (the paper's test start:
      # Va1 open, the PPU in pull) and the blower already at its speed
      initial_openings: [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0]
      initial_blower_speed_radps: 126.0
    gas:
      gas_constant_jpkgk: 286.9
      heat_capacity_ratio: 1.4
      temperature_k: 293.2
      atmospheric_pressure_pa: 101325.0
      air_density_kgpm3: 1.2
      gravity_mps2: 9.81
aeromovel_trip_sequencer:
  ros__parameters:
    tick_s: 0.05
    # every command again every 0.25 s (besides on change): below the plant's command_timeout_s
    # (0.5 s), so the paper's open-loop procedure keeps the watchdog fed (docs/model-notes.md Aeromovel §11)
    republish_period_s: 0.25
    start_s: 0.0
    blower_speed_radps: 126.0
    vp1_opening: 1.0
    # positions (ppu_m, stations) come from line.* in /** above
    inversion_after_ppu_m: 40.0
    # calibrated with the actuators on (docs/model-notes.md Aeromovel §13): Vp1 takes its
    # 3 s stroke to close, so its command comes 14 m (GF) / 31 m (FG, onto the ramp) before the
    # paper's (ideal actuators: 90 m, 125 m); the rear valve's 3 s stroke needs the vent to start
    # at 2 m/s (ideal: 0.5 m/s) to be open when the vehicle stops; the return's valves need ~2 s
    # more to start it (dwell 78 s with ideal actuators)
    brake_distance_m: 104.0
    brake_distance_fg_m: 156.0
    vent_speed_mps: 2.0
    brake_delay_s: 2.5
    brake_ramp_s: 2.0
    brake_pressure_pa: 9400000.0
    hold_pressure_pa: 9400000.0
    stop_speed_mps: 0.05
    stop_hold_s: 1.0
    dwell_s: 73.0
    final_dwell_s: 2.0
    round_trip: 1
aeromovel_sensors:
  ros__parameters:
    # measurement chain of section 5 (aeromovel_twin/model/sensors.py); values not in the paper are ours
    sample_period_s: 0.05         # acquisition period T [s] (= the controller tick)
    speed_window_s: 0.2           # pulses counted over this window W for the speed [s]
    pulse_resolution_m: 0.032     # magnetic pulse pitch [m] (paper: 3.2 cm)
    pressure_noise_std_pa: 30.0   # membrane sensor white noise, 1 sigma [Pa]
    pressure_lag_s: 0.0           # membrane sensor first-order lag [s] (0 = none)
    ppu_pressure_noise_std_pa: 30.0   # PPU distribution pressure transmitter noise, 1 sigma [Pa]
    ppu_pressure_lag_s: 0.05      # its first-order lag [s]
    seed: 0                       # noise generator seed (deterministic runs)
    p1al_offset_pa: 0.0           # chamber 1 sensor zero offset [Pa] (reading = true + offset)
    p2al_offset_pa: 0.0           # chamber 2 sensor zero offset [Pa]
    ppu_offset_pa: 0.0            # PPU transmitter zero offset [Pa]
    encoder_scale: 1.0            # measured / true distance (nominal / real wheel radius)
    encoder_phase: 0.5            # pulse-grid phase at the start [pulses] (0.5: nearest pulse)
    encoder_random_phase: 0       # 1 = a seeded uniform phase instead (field generator)
