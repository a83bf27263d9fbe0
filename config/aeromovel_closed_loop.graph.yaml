# The Aeromovel twin in closed loop (issue 7): the plant and sensors of the paper graph, the trip
# sequencer in its closed-loop mode (phases and set-points only), the trajectory controller
# (jerk-limited profile + cascade on Vp1) and the brake controller (station stop, ABS, mass
# estimate). Read by `pneumatic-twins run aeromovel_closed_loop` and by
# launch/aeromovel_closed_loop.launch.py. docs/control.md describes the loops.
graph: aeromovel_closed_loop
description: Aeromovel Porto Alegre test line, closed-loop round trip (trajectory tracking, brake control, watchdog, ATP)
duration_s: 200.0                  # the round trip with a 30 s dwell at Fazenda
summary: aeromovel_twin.analysis.summary:TripSummary
nodes:
  - name: aeromovel_plant
    executable: aeromovel_plant
    params: [porto_alegre.yaml, aeromovel_closed_loop.yaml]
    remaps: {}
    lockstep_optional: [/aeromovel/atp/reset]   # an operator's reset: does not hold the start
  - name: aeromovel_sensors
    executable: aeromovel_sensors
    params: [porto_alegre.yaml, aeromovel_closed_loop.yaml]
    remaps: {}
    lockstep: true                 # under ros2 launch: the plant waits for it every tick
  - name: aeromovel_atp            # the independent protection: its own braking curve to the buffers
    executable: aeromovel_atp
    params: [porto_alegre.yaml, aeromovel_closed_loop.yaml]
    remaps: {}
    lockstep: true                 # after the sensors, before the controllers
    lockstep_optional: [/aeromovel/atp/reset]   # an operator's reset: does not hold the start
  - name: aeromovel_trip_sequencer  # mode: closed_loop (aeromovel_closed_loop.yaml)
    executable: aeromovel_trip_sequencer
    params: [porto_alegre.yaml, aeromovel_closed_loop.yaml]
    remaps: {}
    lockstep: true                 # acts after the sensors, as on the local backend
    lockstep_optional: [/aeromovel/trip/stop_request]   # an operator's request: does not hold the start
  - name: aeromovel_trajectory_controller
    executable: aeromovel_trajectory_controller
    params: [porto_alegre.yaml, aeromovel_closed_loop.yaml]
    remaps: {}
    lockstep: true                 # after the sequencer (timers in graph-file order)
  - name: aeromovel_brake_controller
    executable: aeromovel_brake_controller
    params: [porto_alegre.yaml, aeromovel_closed_loop.yaml]
    remaps: {}
    lockstep: true                 # last: after the trajectory controller's reference
