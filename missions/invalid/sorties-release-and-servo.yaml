# A gripper release given a servo, and a drop altitude above the survey altitude.
name: bad
grid: {size: [100, 100]}
start: [50, 0]
survey_altitude_m: 30
hotspots:
  - {x: 20, y: 40}
vehicles:
  count: 2
  payload: {sensors: 2, release: gripper, drop_altitude_m: 35, servo: {channel: 9, pwm: 1100}}
