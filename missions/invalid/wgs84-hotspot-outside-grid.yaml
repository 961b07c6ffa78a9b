name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
  - {lat: -3.30, lon: -62.2159}
vehicles: {count: 2}
