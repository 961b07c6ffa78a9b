# A short flight for quick SITL checks: 6 hotspots in a 40 x 40 grid.
name: small-sitl
grid: {size: [40, 40], cell_m: 10.0}
start: [20, 0]
hotspots:
  - {x: 8, y: 12}
  - {x: 30, y: 10}
  - {x: 20, y: 22}
  - {x: 5, y: 35}
  - {x: 35, y: 33}
  - {x: 18, y: 38, weight: 2}
vehicles: {count: 3}
