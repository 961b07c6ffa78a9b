# A vehicle type that is no MAV_TYPE (MAV_TYPE_QUADROTOR is "quadrotor").
name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
vehicles:
  count: 2
  allowed_types: [quadrotor, quadcopter]
