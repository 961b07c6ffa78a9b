# A no-fly strip right across the area leaves two pieces the vehicles cannot join.
name: bad
grid: {size: [100, 100], cell_m: 111.32}
origin: {lat: 0.0, lon: 0.0, alt_m: 0}
start: [20, 20]
search_area:
  polygon: [[0.01, 0.01], [0.01, 0.09], [0.09, 0.09], [0.09, 0.01]]
  no_fly:
    - [[0.0, 0.045], [0.0, 0.055], [0.099, 0.055], [0.099, 0.045]]
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 5}
