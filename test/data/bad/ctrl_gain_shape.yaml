# BAD INPUT: gain of the wrong size
type: gain
G: [[1.0, 2.0]]
