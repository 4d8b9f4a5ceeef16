import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

CONNER = os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml')
DATA = os.path.join(ROOT, 'test', 'data')


@pytest.fixture(scope='session')
def conner():
    from aeroservo_sim.model import load_model
    return load_model(CONNER)
