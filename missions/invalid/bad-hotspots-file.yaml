name: bad
grid: {size: [100, 100]}
start: [50, 0]
hotspots_file: bad-hotspots.geojson
vehicles: {count: 2}
