# Every problem at once: a vertex outside the grid, too few vertices in one
# no-fly zone, another that crosses itself.
name: bad
grid: {size: [100, 100], cell_m: 111.32}
origin: {lat: 0.0, lon: 0.0, alt_m: 0}
start: [50, 50]
search_area:
  polygon: [[0.01, 0.01], [0.01, 0.2], [0.09, 0.09], [0.09, 0.01]]
  no_fly:
    - [[0.04, 0.04], [0.05, 0.05]]
    - [[0.04, 0.04], [0.06, 0.06], [0.06, 0.04], [0.04, 0.06]]
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 5}
