# A grid no machine holds: 10^12 cells of visit counts and heat map.
name: bad
grid: {size: [1000000, 1000000], cell_m: 0.1}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 5}
