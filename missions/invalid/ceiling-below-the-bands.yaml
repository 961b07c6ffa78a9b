name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 2}
survey_altitude_m: 100
safety: {min_separation_m: 8, ceiling_m: 105}
