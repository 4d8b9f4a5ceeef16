# BAD INPUT: unclosed bracket
coordinates: [1, 2
structure: {
