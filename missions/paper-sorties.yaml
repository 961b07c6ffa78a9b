# The paper's setting (paper-20-hotspots.yaml) as a job of sorties (issue 20):
# each of the 5 vehicles carries 2 sensors and a battery of 10 minutes, so the
# 20 hotspots take at least 2 sorties each: release over each hotspot from 8 m,
# home with a quarter of the battery left, 30 s on the ground to swap and reload.
name: paper-sorties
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
  payload: {sensors: 2, release: gripper, drop_altitude_m: 8, dwell_s: 2, drop_tolerance_m: 3}
  battery: {endurance_s: 600, reserve: 0.25, swap_s: 30, confirm_swap: false}
algorithm:
  name: abc-levy-assign
  levy_weight: 3.0
limits: {max_steps: 3000, max_flight_time_s: 3600}
# The autopilot's own battery failsafe stays below the sorties' reserve.
safety: {reserve_battery_pct: 10}
