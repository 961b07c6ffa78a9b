# The paper's setting: a 100 x 100 grid (10 m cells: the XPRIZE Rainforest
# final's 100 hectares), 20 hotspots, 5 vehicles launched from the centre of
# the bottom edge, MaxStepSize 5, LevyWeight 3.
name: paper-20-hotspots
grid: {size: [100, 100], cell_m: 10.0}
origin: {lat: -3.4653, lon: -62.2159, alt_m: 60.0}
start: [50, 0]
survey_altitude_m: 30
cover_radius: 3
max_step: 5
cruise_speed_mps: 8
hotspots:
  - {x: 12, y: 40, weight: 2.0}
  - {x: 25, y: 78, weight: 1.0}
  - {x: 33, y: 15, weight: 1.5}
  - {x: 41, y: 55, weight: 1.0}
  - {x: 8, y: 91, weight: 1.0}
  - {x: 57, y: 33, weight: 2.5}
  - {x: 63, y: 87, weight: 1.0}
  - {x: 70, y: 12, weight: 1.0}
  - {x: 77, y: 61, weight: 3.0}
  - {x: 88, y: 25, weight: 1.0}
  - {x: 93, y: 80, weight: 1.5}
  - {x: 18, y: 63, weight: 1.0}
  - {x: 48, y: 95, weight: 2.0}
  - {x: 52, y: 70, weight: 1.0}
  - {x: 85, y: 45, weight: 1.0}
  - {x: 30, y: 34, weight: 1.0}
  - {x: 66, y: 50, weight: 1.5}
  - {x: 5, y: 20, weight: 1.0}
  - {x: 96, y: 5, weight: 1.0}
  - {x: 38, y: 82, weight: 2.0}
vehicles:
  count: 5
  connect: [udpin:0.0.0.0:14550]
algorithm:
  name: abc-levy-assign
  levy_weight: 3.0
limits: {max_steps: 3000}
