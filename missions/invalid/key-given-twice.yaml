name: bad
grid: {size: [100, 100]}
start: [50, 0]
hotspots:
  - {x: 1, y: 1}
hotspots:
  - {x: 2, y: 2}
vehicles: {count: 2}
