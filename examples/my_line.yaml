# My line: the Aeromovel twin's parameters as `pneumatic-twins calibrate` fitted them to the field
# log examples/run.csv (a round trip; generated data, hidden mass 11795.8 kg, leakage 0.01 m^2,
# valve 0.837: see examples/README.md), on top of config/porto_alegre.yaml, with README's lines:
#   pneumatic-twins field import examples/run.csv --out bags/field1
#   pneumatic-twins calibrate bags/field1 --fit aeromovel_plant.vehicle.mass_kg \
#       aeromovel_plant.leakage.piston_leak_area_m2 aeromovel_plant.valves.vp_k_qm --out cal1/
# (cal1/calibrated.yaml, its comments with the 95 % intervals kept; fit_ok true, residuals x 1.17,
# p1al 0.99, p2al 1.01 x the sensor noise). Use it as any params file:
#   pneumatic-twins run aeromovel --params examples/my_line.yaml
#   pneumatic-twins replay examples/run.csv --out replay2/ --params examples/my_line.yaml
# (test/test_replay_shipped_example.py: that replay matches run.csv to the sensor noise).
# A file for another line would add a `/**:` section with its `line.*` keys (README, "Changing the line").
# aeromovel_plant.vehicle.mass_kg: 11798 (95 % CI 11795.1 .. 11800.9; before 10922) kg
# aeromovel_plant.leakage.piston_leak_area_m2: 0.00995524 (95 % CI 0.00990229 .. 0.0100082; before 0.005) m^2
# aeromovel_plant.valves.vp_k_qm: 0.835016 (95 % CI 0.832882 .. 0.837151; before 0.93) kg/(s Pa^0.5)
aeromovel_plant:
  ros__parameters:
    vehicle:
      mass_kg: 11798.04722593298
    leakage:
      piston_leak_area_m2: 0.009955241090518145
    valves:
      vp_k_qm: 0.835016395549807
