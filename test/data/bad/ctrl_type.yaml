# BAD INPUT: unknown type
type: neural
