name: bad
grid: {size: [100, 100], cell_m: 111.32}
origin: {lat: 0.0, lon: 0.0, alt_m: 0}
start: [50, 50]
search_area:
  polygon: [[0.01, 0.01], [0.01, 0.09], [0.09, 0.09]]
  file: area-two-polygons.geojson
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 5}
