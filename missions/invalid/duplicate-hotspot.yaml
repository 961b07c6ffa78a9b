name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40, weight: 2}
  - {x: 30, y: 30}
  - {x: 12, y: 40}
vehicles: {count: 5}
