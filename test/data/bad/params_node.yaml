# BAD INPUT: a node that does not exist
plantnode:
  ros__parameters:
    speed: 10.0
