# The anti-stall valve twin (paper 000): compressor pressure programme, command-system plant, valve.
# Read by `pneumatic-twins run antistall` and by launch/antistall.launch.py (docs/architecture.md).
graph: antistall
description: Anti-stall valve command system of a jet-engine compressor, engine deceleration and acceleration
duration_s: 10.0                   # the default compressor profile: 5 -> 3 -> 6 bar within 7 s
nodes:
  - name: antistall_compressor     # p2* programme (step, ramp, profile, bag replay) and p_H
    executable: antistall_compressor
    params: [antistall.yaml]
    remaps: {}
    lockstep: true                 # under ros2 launch: the plant waits for it every tick
  - name: antistall_plant          # the clock source: /clock and p_C, p_A, p_B, x, y
    executable: antistall_plant
    params: [antistall.yaml]
    remaps: {}
  - name: antistall_valve          # valve opening, bleed flow, compressor operating point, stall margin
    executable: antistall_valve
    params: [antistall.yaml]
    remaps: {}
    lockstep: true
