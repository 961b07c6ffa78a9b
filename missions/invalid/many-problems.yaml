name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40, weight: 0}
  - [12, 40]
vehicles: {count: 2, sysids: [1, 1]}
algorithm: {levy_weight: -1}
safety: {on_abort: hover}
