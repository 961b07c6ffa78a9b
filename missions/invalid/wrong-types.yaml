name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: twelve, y: 40}
vehicles: {count: "5"}
max_step: [5]
