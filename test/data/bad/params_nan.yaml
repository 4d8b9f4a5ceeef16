# BAD INPUT: NaN airspeed
plant_node:
  ros__parameters:
    speed: .nan
