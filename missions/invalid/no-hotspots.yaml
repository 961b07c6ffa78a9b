name: bad
grid: {size: [100, 100]}
start: [50, 0]
hotspots: []
vehicles: {count: 2}
