# BAD INPUT: negative delay
type: gain
G: [[0, 0, 0, 0]]
delay_steps: -2
