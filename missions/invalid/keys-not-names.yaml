# Keys that are not names: a number, null and a list.
name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
vehicles: {count: 5}
5: five
~: nothing
? [1, 2]
: pair
