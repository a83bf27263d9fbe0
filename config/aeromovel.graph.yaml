# The Aeromovel twin of the Porto Alegre test line (paper 001): plant, sensors, trip sequencer.
# Read by `pneumatic-twins run aeromovel` and by launch/aeromovel.launch.py (docs/architecture.md).
graph: aeromovel
description: Aeromovel Porto Alegre test line, the paper's open-loop round trip Gasometro-Fazenda-Gasometro
duration_s: 240.0                  # the round trip with its stop (section 4.2, figs 9-11)
summary: aeromovel_twin.analysis.summary:TripSummary
nodes:
  - name: aeromovel_plant          # the clock source: publishes /clock and the plant outputs
    executable: aeromovel_plant
    params: [porto_alegre.yaml]
    remaps: {}
    # an operator's commands and the emergency brake (no ATP in this graph): do not hold the start
    lockstep_optional: [/aeromovel/plant/rearm, /aeromovel/atp/emergency_brake, /aeromovel/atp/reset]
  - name: aeromovel_sensors        # the line's measurement chain: /aeromovel/measured/...
    executable: aeromovel_sensors
    params: [porto_alegre.yaml]
    remaps: {}
    lockstep: true                 # under ros2 launch: the plant waits for it every tick
  - name: aeromovel_trip_sequencer # the procedure of section 4.2 on the measured position and speed
    executable: aeromovel_trip_sequencer
    params: [porto_alegre.yaml]
    remaps: {}
    lockstep: true                 # acts after the sensors, as on the local backend
    lockstep_optional: [/aeromovel/measured/balise]   # the balise reader is off in this graph
