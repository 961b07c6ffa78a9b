# The paper's adversarial case: 10 hotspots near the start edge, 10 clustered
# on the far side. Standard ABC and PSO get stuck exploiting the near ten.
name: paper-adversarial
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 10, y: 8}
  - {x: 22, y: 14}
  - {x: 31, y: 5}
  - {x: 40, y: 18}
  - {x: 47, y: 9}
  - {x: 58, y: 16}
  - {x: 64, y: 6}
  - {x: 73, y: 12}
  - {x: 82, y: 19}
  - {x: 91, y: 7}
  - {x: 78, y: 88, weight: 2.0}
  - {x: 82, y: 92, weight: 2.0}
  - {x: 85, y: 86, weight: 2.0}
  - {x: 80, y: 95, weight: 2.0}
  - {x: 88, y: 90, weight: 2.0}
  - {x: 75, y: 93, weight: 2.0}
  - {x: 84, y: 97, weight: 2.0}
  - {x: 90, y: 84, weight: 2.0}
  - {x: 77, y: 84, weight: 2.0}
  - {x: 87, y: 95, weight: 2.0}
vehicles: {count: 5}
algorithm: {name: abc-levy-assign, levy_weight: 3.0}
