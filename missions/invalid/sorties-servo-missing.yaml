# A servo release that does not say which servo.
name: bad
grid: {size: [100, 100]}
start: [50, 0]
hotspots:
  - {x: 20, y: 40}
vehicles:
  count: 2
  payload: {sensors: 2, release: servo}
