# BAD INPUT: NaN gain
type: gain
G: [[.nan, 0, 0, 0]]
