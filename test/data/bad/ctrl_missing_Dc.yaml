# BAD INPUT: state space without Dc
type: state_space
Ac: [[0.5]]
Bc: [[1, 0, 0, 0]]
Cc: [[1]]
