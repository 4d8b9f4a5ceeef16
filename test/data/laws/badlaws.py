import numpy as np
class Raises:
    def __init__(self, n_outputs, n_inputs, dt, **o): self.n = n_inputs
    def reset(self): pass
    def step(self, t, y):
        if t > 0.05:
            raise ValueError('gain schedule out of range')
        return np.zeros(self.n)
class Nan:
    def __init__(self, n_outputs, n_inputs, dt, **o): self.n = n_inputs
    def reset(self): pass
    def step(self, t, y):
        return np.full(self.n, np.nan) if t > 0.01 else np.zeros(self.n)
class Quits:
    def __init__(self, n_outputs, n_inputs, dt, **o): pass
    def reset(self): pass
    def step(self, t, y):
        raise SystemExit(7)
class Nothing:
    def __init__(self, n_outputs, n_inputs, dt, **o): pass
    def reset(self): pass
    def step(self, t, y):
        return None
