# BAD INPUT: parameters not under ros__parameters
plant_node:
  speed: 10.0
