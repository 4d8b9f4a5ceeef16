"""Imported generalized aerodynamic forces (the ZAERO / ZONA6 / Nastran path)."""
import copy

import numpy as np
import pytest
import yaml
from scipy.io import savemat

from aeroservo_sim.analysis.flutter import flutter_point
from aeroservo_sim.model.schema import model_from_dict
from aeroservo_sim.aero.theodorsen import AirfoilGeometry, airfoil_gaf


@pytest.mark.parametrize('fmt', ['npz', 'mat', 'yaml'])
def test_tabulated_forces_give_the_theodorsen_flutter_speed(conner, tmp_path, fmt):
    k = np.linspace(0.0, 3.0, 61)
    Q, Qg = airfoil_gaf(k, AirfoilGeometry(0.127, -0.5, 0.5))
    path = tmp_path / f'gaf.{fmt}'
    if fmt == 'npz':
        np.savez(path, k=k, Qhh=Q, Qhg=Qg)
    elif fmt == 'mat':
        savemat(path, {'k': k, 'Qhh': Q, 'Qhg': Qg})
    else:
        path.write_text(yaml.safe_dump({
            'k': k.tolist(), 'Qhh': {'real': Q.real.tolist(), 'imag': Q.imag.tolist()},
            'Qhg': {'real': Qg.real.tolist(), 'imag': Qg.imag.tolist()}}))
    raw = copy.deepcopy(conner.raw)
    raw['aerodynamics'] = {'type': 'tabulated', 'file': path.name, 'reference_length': 0.127,
                           'gust': True, 'rfa': {'lag_roots': [0.05, 0.2, 0.6, 1.5]}}
    model = model_from_dict(raw, str(tmp_path / 'model.yaml'), str(tmp_path))
    u, f, _ = flutter_point(model, model.nominal_region, np.arange(5.0, 40.0, 0.5))
    u0, f0, _ = flutter_point(conner, conner.nominal_region, np.arange(5.0, 40.0, 0.5))
    assert u == pytest.approx(u0, rel=1e-6) and f == pytest.approx(f0, rel=1e-6)
    assert model.aero.has_gust
    # a changed table changes the content hash, so a stale database is rebuilt
    assert model.content_hash != conner.content_hash
