# Keys a letter or two off: each unknown key says which one it probably is.
name: typo-keys
grid: {size: [40, 40], cell_m: 10.0}
start: [20, 0]
hotspots:
  - {x: 8, y: 12, sigma: 20}
vehicles: {count: 2}
limits: {max_step: 30}
algorithm: {nmae: pso}
