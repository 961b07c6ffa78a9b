# 300 vehicles on one radio: sysids are 1..255, one of them the ground station's.
name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
vehicles:
  count: 300
  connect: [udpin:0.0.0.0:14550]
