name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
  - {x: 140, y: 40}
  - {x: 20, y: -3}
vehicles: {count: 5}
