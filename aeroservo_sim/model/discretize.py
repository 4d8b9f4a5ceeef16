"""Zero-order-hold discretization by one block matrix exponential (Chen & Sulaeman eq. 5).

``expm([[A, B, c], [0, 0, 0]] dt) = [[Ad, Bd, cd], [0, I, 0], [0, 0, 1]]`` gives
``x[k+1] = Ad x[k] + Bd u[k] + cd`` exactly for inputs held over the step.

References
----------
G. F. Franklin, J. D. Powell and M. L. Workman, Digital Control of Dynamic Systems, 3rd ed.,
Addison-Wesley, 1998, sec. 4.3.3 (as in scipy.signal.cont2discrete, method 'zoh').
"""
import numpy as np

# scipy is imported where it is used: a plant node whose database is cached needs none of it
# (importing scipy.linalg costs ~0.5 s of its start; bench/start.py)

__all__ = ['zoh']


def zoh(A, B, c, dt):
    """Discretize ``x' = A x + B u + c`` with a zero-order hold on u.

    Parameters
    ----------
    A : ndarray (n, n)
    B : ndarray (n, m)
    c : ndarray (n,)
        Affine term (offset forces of the region).
    dt : float
        Time step [s], > 0.

    Returns
    -------
    Ad : ndarray (n, n)
    Bd : ndarray (n, m)
    cd : ndarray (n,)
    """
    if not dt > 0:
        raise ValueError(f'time step dt must be > 0 s, got {dt}')
    A = np.asarray(A, float)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f'Parameter A has shape {A.shape} but should be ({n}, {n})')
    B = np.asarray(B, float).reshape(n, -1)
    c = np.asarray(c, float).reshape(n)
    m = B.shape[1]
    big = np.zeros((n + m + 1, n + m + 1))
    big[:n, :n] = A
    big[:n, n:n + m] = B
    big[:n, n + m] = c
    from scipy.linalg import expm
    E = expm(big * dt)
    return E[:n, :n].copy(), E[:n, n:n + m].copy(), E[:n, n + m].copy()
