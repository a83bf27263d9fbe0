# The Aeromovel plant, its sensors and the ATP with a controller of one's own (speed_pi.py, beside
# this file) in place of the trip sequencer: pneumatic-twins run examples/own_controller/speed_pi.graph.yaml
graph: speed_pi
description: the Aeromovel plant, sensors and ATP driven by a user's PI speed controller (Gasometro -> Fazenda)
duration_s: 120.0
summary: aeromovel_twin.analysis.summary:TripSummary
nodes:
  - name: aeromovel_plant
    executable: aeromovel_plant
    params: [porto_alegre.yaml]          # not beside this file: the shipped one
    clock_source: true
  - name: aeromovel_sensors
    executable: aeromovel_sensors
    params: [porto_alegre.yaml]
  - name: aeromovel_atp
    executable: aeromovel_atp
    params: [porto_alegre.yaml, aeromovel_closed_loop.yaml]
  - name: speed_pi
    executable: speed_pi:SpeedPI         # speed_pi.py beside this file
