r"""Design an active flutter-suppression controller for the actuated Conner airfoil.

A linear-quadratic regulator with a Kalman observer (LQG), designed on the nominal linear
sub-system (outside the freeplay band) of ``config/models/conner_actuated.yaml`` at one design
airspeed, in discrete time at the plant's dt, from the measurements a wind-tunnel model has
(plunge, pitch, flap and servo position). The result is a discrete state-space controller file
that the simulator and the controller node both use:

    python examples/design_flutter_suppression.py            # writes the controller YAML
    aeroservo-sim flutter --model config/models/conner_actuated.yaml \\
        --controller config/controllers/flutter_suppression.yaml
    aeroservo-sim run --model config/models/conner_actuated.yaml \\
        --controller config/controllers/flutter_suppression.yaml --speed 26

Edit the weights below and run again: that is the prototyping loop.
"""
import argparse
import os
import sys

import numpy as np
import yaml
from scipy.linalg import solve_discrete_are

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from aeroservo_sim.analysis.closedloop import closed_loop_flutter  # noqa: E402
from aeroservo_sim.engine.controllers import StateSpaceController  # noqa: E402
from aeroservo_sim.model.database import build_subsystems  # noqa: E402
from aeroservo_sim.model.schema import load_model  # noqa: E402

MODEL = os.path.join(ROOT, 'config', 'models', 'conner_actuated.yaml')
OUT = os.path.join(ROOT, 'config', 'controllers', 'flutter_suppression.yaml')

# --- the design choices (edit these) --------------------------------------------------------
DT = 1e-3                 # s, the plant's step
U_DESIGN = 30.0           # m/s, design airspeed (open-loop flutter is 23.8 m/s)
WEIGHTS = {'h': 1e4, 'alpha': 1e2, 'beta': 1.0}   # LQR state weights on the coordinates
RATE_WEIGHT = 0.01        # on the coordinate rates
R_COMMAND = 1.0           # LQR weight on the servo command [1/rad^2]
GUST_NOISE = 1.0          # m/s, process noise entering through the gust column (observer)
STATE_NOISE = 1e-6        # small process noise on every state (observer robustness)
SENSOR_NOISE = {'h': 1e-4, 'alpha': 1e-3, 'beta': 1e-3, 'delta': 1e-3}   # m, rad
DESIGN_DELAY = 2          # steps of transport delay the design tolerates (0: none)
COMMAND_LIMIT = np.radians(15.0)   # rad, servo deflection limit
RATE_LIMIT = 10.0                  # rad/s, servo rate limit


def design(model, speed=U_DESIGN, dt=DT):
    """LQR gain K and observer gain L on the nominal region at ``speed``."""
    sub = build_subsystems(model, speed, dt)
    r = model.nominal_region
    A, B = sub.Ad[r], sub.Bd[r]
    Bu = B[:, :1]                                   # the servo command
    Bw = B[:, sub.inputs.index('gust_velocity')][:, None]
    C = sub.C[r]
    A, Bu, Bw, C = with_delay(A, Bu, Bw, C, DESIGN_DELAY)
    n = A.shape[0]
    names = model.coordinate_names
    Q = np.zeros((n, n))
    for name, w in WEIGHTS.items():
        i = names.index(name)
        Q[i, i] = w
        Q[model.n + i, model.n + i] = RATE_WEIGHT * w
    R = np.array([[R_COMMAND]])
    P = solve_discrete_are(A, Bu, Q, R)
    K = np.linalg.solve(R + Bu.T @ P @ Bu, Bu.T @ P @ A)
    W = GUST_NOISE ** 2 * Bw @ Bw.T + STATE_NOISE ** 2 * np.eye(n)
    V = np.diag([SENSOR_NOISE[o] ** 2 for o in sub.outputs])
    S = solve_discrete_are(A.T, C.T, W, V)
    L = A @ S @ C.T @ np.linalg.inv(C @ S @ C.T + V)    # predictor-form Kalman gain
    Ac = A - Bu @ K - L @ C
    return StateSpaceController(Ac, L, -K, np.zeros((1, C.shape[0]))), sub


def with_delay(A, Bu, Bw, C, d):
    """The plant seen through a d-step command delay: states [x, u[k-1], ..., u[k-d]]."""
    if d == 0:
        return A, Bu, Bw, C
    n, m = A.shape[0], Bu.shape[1]
    Aa = np.zeros((n + d * m, n + d * m))
    Aa[:n, :n] = A
    Aa[:n, n + (d - 1) * m:] = Bu                   # the oldest command acts on the plant
    for j in range(1, d):
        Aa[n + j * m:n + (j + 1) * m, n + (j - 1) * m:n + j * m] = np.eye(m)
    Ba = np.zeros((n + d * m, m))
    Ba[n:n + m] = np.eye(m)                         # the new command enters the line
    Bwa = np.vstack([Bw, np.zeros((d * m, Bw.shape[1]))])
    Ca = np.hstack([C, np.zeros((C.shape[0], d * m))])
    return Aa, Ba, Bwa, Ca


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--out', default=OUT, help=f'controller file to write ({OUT})')
    args = p.parse_args(argv)
    model = load_model(MODEL)
    ctrl, sub = design(model)
    u_ol = closed_loop_flutter(model, DT, _zero(sub), np.arange(5.0, 40.0, 0.25))
    u_cl = closed_loop_flutter(model, DT, ctrl, np.arange(5.0, 60.0, 0.25))
    Ac, Bc, Cc, Dc = ctrl.linear_form()
    doc = {
        'description': (f'LQG flutter suppression for conner_actuated, designed at '
                        f'{U_DESIGN} m/s, dt = {DT} s, for a {DESIGN_DELAY}-step delay, by '
                        f'examples/design_flutter_suppression.py;'
                        f' closed-loop flutter {u_cl[0]:.2f} m/s ({u_cl[1]:.2f} Hz) vs open '
                        f'loop {u_ol[0]:.2f} m/s'),
        'type': 'state_space',
        'Ac': Ac.tolist(), 'Bc': Bc.tolist(), 'Cc': Cc.tolist(), 'Dc': Dc.tolist(),
        'command_limit': float(COMMAND_LIMIT), 'rate_limit': float(RATE_LIMIT),
    }
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, 'w') as f:
        f.write('# Generated by examples/design_flutter_suppression.py; '
                'edit the script, not this.\n')
        yaml.safe_dump(doc, f, default_flow_style=None, width=100)
    print(f'open-loop flutter {u_ol[0]:.3f} m/s at {u_ol[1]:.3f} Hz')
    print(f'closed-loop flutter {u_cl[0]:.3f} m/s at {u_cl[1]:.3f} Hz '
          f'({100 * (u_cl[0] / u_ol[0] - 1):+.1f} %)' if u_cl[0]
          else 'closed loop stable to 60 m/s')
    print(f'wrote {args.out}')


def _zero(sub):
    from aeroservo_sim.engine.controllers import ZeroController
    return ZeroController(len(sub.outputs), 1)


if __name__ == '__main__':
    main()
