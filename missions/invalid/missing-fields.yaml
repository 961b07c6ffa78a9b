name: bad
grid: {size: [100, 100]}
hotspots:
  - {x: 12, y: 40}
