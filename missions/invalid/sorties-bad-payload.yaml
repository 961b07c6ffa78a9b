# Sensors, a release and batteries with values out of their range.
name: bad
grid: {size: [100, 100]}
start: [50, 0]
survey_altitude_m: 30
hotspots:
  - {x: 20, y: 40}
vehicles:
  count: 2
  payload: {sensors: 0, release: magnet, drop_altitude_m: 35, dwell_s: -1}
  battery: {endurance_s: 1200, reserve: 1, swap_s: 180}
