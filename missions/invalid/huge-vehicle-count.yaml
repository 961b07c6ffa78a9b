# An absurd vehicle count (a typo of a few zeros).
name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 500000000}
