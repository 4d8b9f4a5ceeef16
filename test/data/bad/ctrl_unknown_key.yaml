# BAD INPUT: misspelt key
type: gain
gain: [[0, 0, 0, 0]]
