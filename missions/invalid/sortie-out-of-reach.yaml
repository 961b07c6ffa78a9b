# A 1 km field from a launch point in one corner, on batteries of 5 minutes:
# the far corner is farther than a sortie can fly out and back.
name: bad
grid: {size: [100, 100], cell_m: 10}
start: [0, 0]
cruise_speed_mps: 5
hotspots:
  - {x: 20, y: 20}
  - {x: 90, y: 95}
vehicles:
  count: 3
  payload: {sensors: 4, dwell_s: 2}
  battery: {endurance_s: 300, reserve: 0.2, swap_s: 120}
