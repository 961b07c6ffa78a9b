name: bad
grid: {size: [100, 100]}
start: [50, 100]
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 5}
