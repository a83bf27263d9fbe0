"""Topic names of the Aeromovel twin, in one place (the README's topic table lists them with units).

std_msgs/msg/Float64 unless noted; SI units; pressures absolute in Pa; position x in m from Gasometro
towards Fazenda. Keys are the plant-output / measurement / command names used by the nodes.
"""

CLOCK = "/clock"                                            # rosgraph_msgs/msg/Clock

#: plant outputs (aeromovel_twin.model.plant.outputs key -> topic)
POSITION = "/aeromovel/vehicle/position"                    # m
SPEED = "/aeromovel/vehicle/speed"                          # m/s
ACCELERATION = "/aeromovel/vehicle/acceleration"            # m/s^2
P1AL = "/aeromovel/chamber1/pressure"                       # Pa, on the piston face (p1al)
P2AL = "/aeromovel/chamber2/pressure"                       # Pa, on the piston face (p2al)
P1 = "/aeromovel/chamber1/entrance_pressure"                # Pa, entrance (p1, eq. 11)
P2 = "/aeromovel/chamber2/entrance_pressure"                # Pa, entrance (p2, eq. 13)
PPU_OUTLET = "/aeromovel/ppu/outlet_pressure"               # Pa (p0, eq. 15)
PPU_INLET = "/aeromovel/ppu/inlet_pressure"                 # Pa (p-1, eq. 16)
PPU_DISTRIBUTION = "/aeromovel/ppu/distribution_pressure"   # Pa (p0-1, eq. 17)
BLOWER_MASS_FLOW = "/aeromovel/blower/mass_flow"            # kg/s
BLOWER_POWER = "/aeromovel/blower/shaft_power"              # W
BRAKE_PRESSURE = "/aeromovel/brake/pressure"                # Pa, the cylinders' (actuator state)
BLOWER_SPEED = "/aeromovel/blower/speed"                    # rad/s, the rotor's (actuator state)
BLOWER_TORQUE = "/aeromovel/blower/motor_torque"            # N m, the drive's
#: the valves' actual openings 0..1 (actuator states; the commands are set-points)
VALVE_POSITIONS = {
    "vp1_position": "/aeromovel/valves/vp1/position",
    "vp2_position": "/aeromovel/valves/vp2/position",
    "va1_position": "/aeromovel/valves/va1/position",
    "va2_position": "/aeromovel/valves/va2/position",
}
PPU_VALVE_POSITIONS = "/aeromovel/ppu/valve_positions"      # Float64MultiArray, valves 1-4, 0..1
WHEEL_SPEEDS = "/aeromovel/wheels/angular_speed"            # Float64MultiArray, rad/s per truck
PLANT_STATUS = "/aeromovel/plant/status"                    # String: ok | fault: <reason>
#: the plant status while the ATP's emergency brake is latched (only the ATP reset clears it)
EMERGENCY_BRAKE_STATUS = "fault: emergency brake (ATP)"
PLANT_REARM = "/aeromovel/plant/rearm"                      # Bool (subscribed): True re-arms

#: what the line measures (aeromovel_sensors)
MEASURED_POSITION = "/aeromovel/measured/position"
MEASURED_SPEED = "/aeromovel/measured/speed"
MEASURED_ACCELERATION = "/aeromovel/measured/acceleration"
MEASURED_P1AL = "/aeromovel/measured/chamber1/pressure"
MEASURED_P2AL = "/aeromovel/measured/chamber2/pressure"
MEASURED_PPU_PRESSURE = "/aeromovel/measured/ppu_pressure"  # Pa abs, the PPU distribution p0-1
MEASURED_BALISE = "/aeromovel/measured/balise"            # Float64MultiArray [index, known position m, encoder position at the passage m]

#: commands (aeromovel_twin.model.plant.Inputs field -> topic)
COMMANDS = {
    "vp1": "/aeromovel/valves/vp1/command",                 # opening 0..1
    "vp2": "/aeromovel/valves/vp2/command",
    "va1": "/aeromovel/valves/va1/command",
    "va2": "/aeromovel/valves/va2/command",
    "ppu_mode": "/aeromovel/ppu/mode",                      # String: push | pull | push_pull | off
    "blower_speed_radps": "/aeromovel/blower/speed_command",  # rad/s
    "brake_pressure_pa": "/aeromovel/brake/pressure_command",  # Pa
}
STRING_COMMANDS = ("ppu_mode",)
PHASE = "/aeromovel/trip/phase"                             # String

#: closed loop (docs/control.md)
TRAJECTORY_REFERENCE = "/aeromovel/trajectory/reference"    # Float64MultiArray [x_ref_m, v_ref_mps, a_ref_mps2, target_m, segment]
TRIP_SETPOINT = "/aeromovel/trip/setpoint"                  # Float64MultiArray [target_m, stop_now (0|1)]
STOP_REQUEST = "/aeromovel/trip/stop_request"               # String: next_station | immediate | cancel
MASS_ESTIMATE = "/aeromovel/control/mass_estimate"          # Float64, kg
MEASURED_WHEEL_SPEEDS = "/aeromovel/measured/wheel_speeds"  # Float64MultiArray, rad/s per truck
ABS_ACTIVE = "/aeromovel/control/abs_active"              # Bool: the ABS is releasing a truck (brake controller)
WHEEL_SLIP = "/aeromovel/control/wheel_slip"                # Float64MultiArray: measured slip per truck (brake controller)
TRIP_FAULT = "/aeromovel/trip/fault"                        # String: the sequencer's supervision fault ("" = none; "missed_stop: ...")

#: the independent protection (ATP, aeromovel_twin/control/atp.py; docs/control.md "ATP")
ATP_EMERGENCY_BRAKE = "/aeromovel/atp/emergency_brake"      # Bool, every sample: True = emergency brake (latched in the plant)
ATP_RESET = "/aeromovel/atp/reset"                          # Bool (an operator's): True at standstill clears the ATP and the plant's latch
ATP_FAULT = "/aeromovel/atp/fault"                          # String: "" = none; "overspeed: ..." | "end_of_line: ..."
ATP_STATUS = "/aeromovel/atp/status"                        # Float64MultiArray [v_perm_mps, v_mps, distance_to_buffer_m, tripped (0|1)]
