# BAD INPUT: a misspelt parameter
plant_node:
  ros__parameters:
    sped: 10.0
