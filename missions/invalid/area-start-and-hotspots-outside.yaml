# The start below the area, one hotspot outside it, one in its no-fly zone.
name: bad
grid: {size: [100, 100], cell_m: 111.32}
origin: {lat: 0.0, lon: 0.0, alt_m: 0}
start: [50, 2]
search_area:
  polygon: [[0.01, 0.01], [0.01, 0.09], [0.09, 0.09], [0.09, 0.01]]
  no_fly:
    - [[0.04, 0.04], [0.04, 0.06], [0.06, 0.06], [0.06, 0.04]]
hotspots:
  - {x: 12, y: 40}
  - {x: 95, y: 40, sigma_m: 20}
  - {x: 50, y: 50, p_exists: 0.5}
vehicles: {count: 5}
