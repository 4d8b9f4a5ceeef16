# BAD INPUT: broken YAML
type: gain
G: [[1, 0, 0
