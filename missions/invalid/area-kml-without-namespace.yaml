# The KML beside it lacks the KML namespace (xmlns), so no KML reader sees its polygon.
name: bad
grid: {size: [100, 100], cell_m: 111.32}
origin: {lat: 0.0, lon: 0.0, alt_m: 0}
start: [50, 50]
search_area: {file: area-no-namespace.kml}
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 5}
