# My line: the Aeromovel twin's parameters as `pneumatic-twins calibrate` fitted them to the field
# log examples/run.csv (a round trip; generated data, see examples/README.md), on top of
# config/porto_alegre.yaml:
#   pneumatic-twins calibrate examples/run.csv --fit aeromovel_plant.vehicle.mass_kg \
#       aeromovel_plant.leakage.piston_leak_area_m2 aeromovel_plant.valves.vp_k_qm --out cal1/
# (cal1/calibrated.yaml, the comments with the 95 % intervals kept). Use it as any params file:
#   pneumatic-twins run aeromovel --params examples/my_line.yaml
#   pneumatic-twins replay examples/run.csv --out replay2/ --params examples/my_line.yaml
# A file for another line would add a `/**:` section with its `line.*` keys (README, "Changing the line").
# aeromovel_plant.vehicle.mass_kg: 12560.3 (95 % CI 12560.2 .. 12560.4; before 10922) kg
# aeromovel_plant.leakage.piston_leak_area_m2: 0.0100013 (95 % CI 0.0099997 .. 0.010003; before 0.005) m^2
# aeromovel_plant.valves.vp_k_qm: 0.837157 (95 % CI 0.837074 .. 0.83724; before 0.93) kg/(s Pa^0.5)
aeromovel_plant:
  ros__parameters:
    vehicle:
      mass_kg: 12560.289798395586
    leakage:
      piston_leak_area_m2: 0.010001326586440887
    valves:
      vp_k_qm: 0.8371571361788046
