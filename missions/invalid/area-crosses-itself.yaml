# A bow tie: the polygon's edges cross. Its lat/lon are [lat, lon].
name: bad
grid: {size: [100, 100], cell_m: 111.32}
origin: {lat: 0.0, lon: 0.0, alt_m: 0}
start: [50, 10]
search_area:
  polygon: [[0.01, 0.01], [0.09, 0.09], [0.09, 0.01], [0.01, 0.09]]
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 5}
