# BAD INPUT: YAML that does not parse
plant_node:
  ros__parameters: {dt: 0.001
