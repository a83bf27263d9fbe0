# Closed-loop Aeromovel graph (config/aeromovel_closed_loop.graph.yaml): the values that differ from
# config/porto_alegre.yaml (read after it) and the controllers' parameters. SI units; every key is
# described in docs/control.md and in the parameter specs (aeromovel_twin/control/*.py).
aeromovel_plant:
  ros__parameters:
    # the actuators are on (config/porto_alegre.yaml: docs/model-notes.md Aeromovel §13), with
    # the settings under which the closed loop holds its 5 cm and comfort targets for 5 620 ..
    # 11 500 kg (docs/control.md, "Actuators"): Vp1 0.5 s (at the edge of what a 1 m^2 valve's
    # actuator with volume boosters does), Va1, Va2 and the PPU valves 1 s, positioners 0.05 s,
    # the brake cylinders' full pressure in 0.3 s (lag 0.15 s), a light blower rotor
    # (250 kg m^2) on a 15 s drive ramp, at its 180 rad/s from the start (as in the paper's tests)
    actuators:
      enabled: 1
      vp_stroke_time_s: 0.5
      va_stroke_time_s: 1.0
      ppu_stroke_time_s: 1.0
      valve_lag_s: 0.05
      brake_rise_time_s: 0.3
      brake_lag_s: 0.15
      blower_inertia_kgm2: 250.0
      blower_ramp_s: 15.0
      initial_blower_speed_radps: 180.0
aeromovel_trip_sequencer:
  ros__parameters:
    mode: closed_loop
    dwell_s: 30.0
    closed_loop:
      inversion_after_ppu_m: 1.5
      rearm_after_s: 1.0
      alive_timeout_s: 0.5
      arrival_window_m: 0.30        # an arrival only at rest within +-0.30 m of the station, else missed_stop
      missed_stop_wait_s: 2.0       # then the recovery creep to the station ...
      creep_speed_mps: 0.3          # ... at most this fast
      max_creeps: 3
      braking_decel_min_mps2: 0.5   # a braking segment is accepted where v^2 / (2 * this) + slack covers the distance left
      braking_slack_m: 5.0
      target_tolerance_m: 1.0       # ... and its target is the leg's station within this (unless stopping on the line)
aeromovel_trajectory_controller:
  ros__parameters:
    tick_s: 0.05
    republish_period_s: 0.25       # on change, and all again every 0.25 s (< the plant's command_timeout_s 0.5)
    air_brake_stand_in: 0          # 1: the trajectory controller also brakes (a graph without the brake controller)
    profile:
      v_max_mps: 12.5              # the coordinated mode's loaded leg 71.7 s (target <= 72 s; 12: 73.2 s)
      a_max_mps2: 1.0
      j_max_mps3: 1.0
      d_max_mps2: 0.7              # the station approach, flown by the brake controller
      jd_max_mps3: 0.7
      approach_from_state: 1       # the reference re-planned from the measured state at the hand-over (as the brake flies it)
    cascade:
      # 0: Vp1 aperture (Sobczyk et al.), 1: blower speed (Boulter), 2: both coordinated: the
      # blower speed set for the reference (now and coord_preview_s ahead) with Vp1 at
      # coord_vp1_opening, Vp1 regulating fast around it (2.78 kWh per loaded round trip; mode 0,
      # the blower at a fixed 180 rad/s and Vp1 throttling: 8.2 kWh; docs/control.md, "Energy")
      mode: 2
      coord_vp1_opening: 0.9
      coord_trim_radps2: 1.0
      coord_trim_max_radps: 80.0
      coord_preview_s: 1.5
      coord_inversion_lead_s: 2.0      # full blower speed from 2 s before the PPU junction to 2 s after it (3 s / 3 s: 0.14 kWh
      coord_inversion_trail_s: 2.0     # more per loaded round trip, Vp1 throttling the full speed; other windows flipped marginal matrix rows)
      coord_min_speed_radps: 40.0
      approach_preview_s: 2.5        # no catch-up in the last 2.5 s before the station approach (planned from the measured state): valves 1 s, empty: |jerk| into the braking 0.9995 -> 0.73 (1.5 s: the ATP test's lost brake controller coasted into the line's end; 2 s: 1 of 1 000 Monte Carlo runs 0.069 m short)
      va_stroke_time_s: 1.0          # the valve ahead opens this much before the cushion ahead reaches p_atm (PPU inversion dip)
      k_x_1ps2: 0.1
      k_v_1ps: 0.6
      k_i_1ps2: 0.15
      a_cmd_max_mps2: 0.93           # the departure's true |a| stays <= 1 with Vp1's overshoot (0.95: 1.005-1.01 empty with 1 s valves or mu 0.015; 0.92: v_max 13 overshoots into the ATP's 13.5 m/s)
      j_cmd_max_mps3: 0.8
      grade_preview_s: 0.6            # the valves' lag: 0.5 gave |jerk| 1.03 at the ramp (loaded, FG)
      k_p_1ps: 4.0
      nominal_mass_kg: 5620.0
      mass_estimate_after_mps: 1.5   # the departure of the loaded vehicle on the nominal (empty) mass ends earlier: its leg 72.8 -> 71.7 s
      blower_speed_radps: 180.0
      vent_margin_pa: 50.0
      vent_deadband_kgps: 0.3
      valve_step: 0.02
      blower_margin_pa: 0.0
      hold_pressure_pa: 9400000.0
      slide_slip: 0.1               # wheel slide: filtered measured slip above this limits the acceleration
      slide_filter_s: 0.2
      slide_decrease_mps3: 0.4
      slide_recover_mps3: 0.2
      slide_accel_min_mps2: 0.1
aeromovel_brake_controller:
  ros__parameters:
    brake_control:
      # the air brake's valves (1 s stroke) overshoot the demand by up to 0.05 m/s^2: the PID's
      # deceleration stays below 0.9 so that the true one stays below 1 m/s^2 (an immediate stop
      # at cruise reached 1.006 with 0.95)
      comfort_decel_mps2: 0.9
      # the encoder correction of the odometry with its speed-bias integral, critically damped
      # (bias = blend^2 / 4): the wheels' braking creep on mu 0.015 (empty vehicle) left the
      # position estimate 0.15 m behind and the stop +0.10 m past Fazenda; now +0.010 m (2.0 / 1.0:
      # +0.007 m there, but +0.086 m at Gasometro in blower-speed mode)
      position_blend_1ps: 1.5
      position_bias_1ps2: 0.56
      # the stop planned from the measured entry state to the station (StopReference), not flown
      # on the trajectory's reference: a vehicle that enters the braking behind that reference
      # (the coordinated blower's cruise) chased it and stopped 0.15-0.21 m short
      plan_from_entry: 1
      jerk_mps3: 0.7                # the planned stop's jerk: the profile's jd_max_mps3
aeromovel_sensors:
  ros__parameters:
    # the balise reader (aeromovel_twin/model/sensors.py BaliseReader): the controllers' position fix
    # at line.balise_positions_m (config/porto_alegre.yaml; control/position_fix.py)
    balise:
      enabled: 1
aeromovel_atp:
  ros__parameters:
    tick_s: 0.05
    # the independent protection (aeromovel_twin/control/atp.py; docs/model-notes.md Aeromovel §14):
    # braking curve (ATP1) to the buffer faces with the guaranteed emergency deceleration, the
    # reaction time and the margin; a trip above the curve + tolerance or the line limit
    atp:
      a_ebd_mps2: 1.0
      reaction_time_s: 0.5
      margin_m: 0.5
      speed_tolerance_mps: 0.5
      v_max_mps: 13.5
      buffer_length_m: 2.0
      standstill_mps: 0.01
