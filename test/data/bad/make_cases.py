"""Write the bad-input cases of issue 14 (limits) into this folder: ``python make_cases.py``.

Most are the shipped Conner model with one entry made hostile (a comment at the top says
which); the binary ones (.npz, .mat) cannot be written by hand. The expected messages are in
``expected.json``. Cases that must be large (a 245 MB matrix, 260 000 values, ``/dev/zero``)
or must hold the model's content hash (a database) are made by the tests themselves.
"""
import json
import os
import re

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CONNER = os.path.join(HERE, '..', '..', '..', 'config', 'models', 'conner_freeplay.yaml')


def conner(comment, *substitutions):
    """The Conner model's text with ``(pattern, replacement)`` substitutions (each must hit)."""
    text = open(CONNER).read()
    for pattern, replacement in substitutions:
        text, count = re.subn(pattern, lambda m: replacement, text, count=1, flags=re.M)
        assert count == 1, pattern
    return f'# BAD INPUT: {comment}\n' + text


def k_beta(comment, value):
    return conner(comment, (r'^  K_beta: 3\.9 .*$', f'  K_beta: {value}'))


def tabulated(comment, table):
    return conner(comment, (r'^aerodynamics:\n(  .*\n)+', 'aerodynamics: {type: tabulated, file: '
                            f'{table}, reference_length: 0.127, gust: true}}\n'))


def laughs(levels=9):
    """A "billion laughs": level j repeats level j - 1 nine times (9**levels strings)."""
    rows = ['  - &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]']
    for j in range(1, levels):
        rows.append(f'  - &a{j} [' + ', '.join([f'*a{j - 1}'] * 9) + ']')
    return '\n'.join(rows)


def theodorsen_table():
    from aeroservo_sim.aero.theodorsen import AirfoilGeometry, airfoil_gaf
    k = np.linspace(0.0, 3.0, 61)
    Q, Qg = airfoil_gaf(k, AirfoilGeometry(0.127, -0.5, 0.5))
    return k, Q, Qg


YAML = {
    'model_pow_tower.yaml': k_beta('9**9**9 (a 370-million-digit integer)', '9**9**9'),
    'model_pow_tower10.yaml': k_beta('10**10**10', '10**10**10'),
    'model_negative_base.yaml': k_beta('a complex number', '(-8)**0.5'),
    'model_chained_plus.yaml': k_beta('1500 chained +', '+'.join(['1'] * 1500)),
    'model_chained_minus.yaml': k_beta('1500 unary -', '"' + '-' * 1500 + '1"'),
    'model_unary_100k.yaml': k_beta('100 000 unary -', '"' + '-' * 100_000 + '1"'),
    'model_nested_minus.yaml': k_beta('400 unary - within the length limit',
                                      '"' + '-' * 400 + '1"'),
    'model_int_5000_digits.yaml': k_beta('a 5000-digit integer', '9' * 5000),
    'model_int_in_expression.yaml': k_beta('a 400-digit integer in an expression',
                                           '"2 * ' + '9' * 400 + '"'),
    'model_laughs_name.yaml': conner('a billion laughs in name',
                                     (r'^name: conner_freeplay$', 'name:\n' + laughs())),
    'model_laughs_description.yaml': conner(
        'a billion laughs in description',
        (r'^description: >\n(  .*\n)+', 'description:\n' + laughs() + '\n')),
    'model_duplicate_structure.yaml': conner(
        'a second structure: (was silently last-wins)',
        (r'^aerodynamics:', 'structure:\n  M: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n'
                            '  K: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\naerodynamics:')),
    'model_duplicate_density.yaml': conner('flight.density twice',
                                           (r'^  density: 1\.225 .*$',
                                            '  density: 1.225\n  density: 0.5')),
    'model_name_nul.yaml': conner('a NUL byte in name',
                                  (r'^name: conner_freeplay$', 'name: "conner\\0freeplay"')),
    'model_name_absolute.yaml': conner('an absolute path as name',
                                       (r'^name: conner_freeplay$', 'name: /tmp/evil')),
    'model_name_dotdot.yaml': conner('a relative path out of the cache as name',
                                     (r'^name: conner_freeplay$', 'name: ../../../evil')),
    'model_deep_nesting.yaml': conner('lists nested 100 deep',
                                      (r'^name: conner_freeplay$',
                                       'name: conner_freeplay\ndescription: ' + '[' * 100
                                       + ']' * 100)),
    'model_python_tag.yaml': conner('a Python object tag',
                                    (r'^name: conner_freeplay$',
                                     'name: !!python/object/apply:os.system ["true"]')),
    'model_timestamp_invalid.yaml': conner('a date that is none (yaml.safe_load: ValueError)',
                                           (r'^description: >', 'description: 2024-13-45\n'
                                                                'notes: >')),
    'model_two_documents.yaml': conner('a second YAML document', (r'\Z', '---\nname: other\n')),
    'model_table_qhg_columns.yaml': tabulated('Qhg of shape (n_k, n, 7) (was truncated)',
                                              'gaf_qhg_7.npz'),
    'model_table_qhg_rows.yaml': tabulated('Qhg with one reduced frequency too few',
                                           'gaf_qhg_rows.npz'),
    'model_table_k_column.yaml': tabulated('k as a 61 x 1 column in an .npz (exact shapes)',
                                           'gaf_k_column.npz'),
    'model_K_unsymmetric.yaml': conner('a stiffness matrix that is not symmetric',
                                       (r'^  K: \[\[2818.8, 0, 0\],', '  K: [[2818.8, 0, 40],')),
    'model_table_k_empty.yaml': tabulated('no reduced frequencies', 'gaf_k_empty.npz'),
    'model_table_k_text.yaml': tabulated('k as strings', 'gaf_k_text.npz'),
    'model_table_record.yaml': tabulated('Qhh as a structured array', 'gaf_qhh_record.npz'),
    'model_table_cell.yaml': tabulated('a MATLAB cell array', 'gaf_cell.mat'),
    'model_table_yaml_text.yaml': tabulated('k as words in a YAML table', 'gaf_text.yaml'),
    'model_lag_roots_many.yaml': conner(
        '40 lag roots', (r'^    lag_roots: .*$', '    lag_roots: ['
                         + ', '.join(f'{0.05 * (j + 1):.2f}' for j in range(40)) + ']')),
    'model_n_k_huge.yaml': conner('a billion reduced frequencies',
                                  (r'^    n_k: 61$', '    n_k: 1000000000')),
    'model_flutter_scan_huge.yaml': conner('a flutter scan of 1e12 points',
                                           (r'^  speeds: \[.*$', '  speeds: [6.453, 10.3, '
                                                                 '17.447]\n  flutter_scan: '
                                                                 '[1.0, 50.0, 1000000000000]')),
    'model_speeds_many.yaml': conner('65 airspeeds built in advance',
                                     (r'^  speeds: \[.*$', '  speeds: [' + ', '.join(
                                         f'{1.0 + j:.1f}' for j in range(65)) + ']')),
    'model_speed_huge.yaml': conner('an airspeed of 1e300 m/s',
                                    (r'^  speed: 17\.447 .*$', '  speed: 1.0e+300')),
}

CONTROLLERS = {
    'ctrl_command_limit_text.yaml': 'command_limit: "abc"',
    'ctrl_delay_huge.yaml': 'delay_steps: 100000000',
    'ctrl_delay_float.yaml': 'delay_steps: 1.0e+8',
    'ctrl_delay_1e8.yaml': 'delay_steps: 1e8',
    'ctrl_noise_text.yaml': 'sensor_noise: loud',
    'ctrl_noise_length.yaml': 'sensor_noise: [0.1, 0.2]',
    'ctrl_seed_text.yaml': 'noise_seed: abc\nsensor_noise: 0.01',
    'ctrl_seed_negative.yaml': 'noise_seed: -1\nsensor_noise: 0.01',
    'ctrl_bandwidth_text.yaml': 'sensor_bandwidth: fast',
    'ctrl_rate_limit_negative.yaml': 'rate_limit: -1.0',
    'ctrl_int_digits.yaml': None,
    'ctrl_duplicate_key.yaml': None,
    'ctrl_laughs.yaml': None,
    'ctrl_type_list.yaml': None,
    'ctrl_scheduled_text.yaml': None,
    'ctrl_class_wrong_length.yaml': None,
}
CONTROLLER_TEXT = {
    'ctrl_int_digits.yaml': 'type: gain\nG: [[0, ' + '9' * 400 + ', 0, 0]]\n',
    'ctrl_duplicate_key.yaml': 'type: gain\nG: [[0, -0.8, -0.3, 0]]\nG: [[0, 0, 0, 0]]\n',
    'ctrl_laughs.yaml': 'type: gain\nG: [[0, 0, 0, 0]]\ndescription:\n' + laughs() + '\n',
    'ctrl_type_list.yaml': 'type: [gain]\nG: [[0, 0, 0, 0]]\n',
    'ctrl_scheduled_text.yaml': ('type: scheduled_gain\ncoefficients: [0, 0, 1, 0]\n'
                                 'breakpoints: [low]\ngains: [[[0, 0, 0, 0]], [[0, 0, 0, 0]]]\n'),
    'ctrl_class_wrong_length.yaml': 'type: class\nclass: user_law:WrongLength\n',
}

PARAMETERS = {
    'params_duplicate.yaml': ('plant_node:\n  ros__parameters:\n    speed: 10.0\n'
                              '    speed: 12.0\n'),
    'params_laughs.yaml': ('plant_node:\n  ros__parameters:\n    initial:\n'
                           + laughs().replace('  - ', '      - ') + '\n'),
}


def _database_cases():
    """``(file, metadata)`` of the database cases, in the current format version."""
    from aeroservo_sim.model.database import FORMAT_VERSION as V
    return (('db_meta_list.npz', [1, 2, 3]), ('db_meta_number.npz', 3),
            ('db_meta_no_states.npz', {'format_version': V, 'model_hash': 'x', 'dt': 0.001,
                                       'speeds': [10.0], 'inputs': [], 'regions': []}),
            ('db_meta_speeds_text.npz', {'format_version': V, 'model_hash': 'x', 'dt': 0.001,
                                         'speeds': ['fast'], 'states': [], 'inputs': [],
                                         'regions': []}),
            ('db_meta_digests.npz', {'format_version': V, 'model_hash': 'x', 'dt': 0.001,
                                     'speeds': [10.0], 'states': [], 'inputs': [],
                                     'regions': [], 'digests': ['forged']}))


def write_binary():
    k, Q, Qg = theodorsen_table()
    np.savez(os.path.join(HERE, 'gaf_qhg_7.npz'), k=k, Qhh=Q, Qhg=np.repeat(Qg, 7, axis=2))
    np.savez(os.path.join(HERE, 'gaf_qhg_rows.npz'), k=k, Qhh=Q, Qhg=Qg[:-1])
    np.savez(os.path.join(HERE, 'gaf_k_column.npz'), k=k[:, None], Qhh=Q, Qhg=Qg)
    np.savez(os.path.join(HERE, 'gaf_k_empty.npz'), k=np.zeros(0), Qhh=np.zeros((0, 3, 3)))
    np.savez(os.path.join(HERE, 'gaf_k_text.npz'), k=k.astype(str), Qhh=Q)
    record = np.zeros(Q.shape, dtype=[('re', float), ('im', float)])
    np.savez(os.path.join(HERE, 'gaf_qhh_record.npz'), k=k, Qhh=record)
    from scipy.io import savemat
    cell = np.empty((1, 2), dtype=object)
    cell[0, 0], cell[0, 1] = Q[:30], Q[30:]
    savemat(os.path.join(HERE, 'gaf_cell.mat'), {'k': k, 'Qhh': cell})
    with open(os.path.join(HERE, 'gaf_text.yaml'), 'w') as f:
        f.write('# BAD INPUT: reduced frequencies as words\nk: [zero, one, two]\n'
                'Qhh: {real: [[[0]]], imag: [[[0]]]}\n')
    # databases whose metadata is not what a database needs (no model hash needed: the
    # metadata is refused before it is compared with the model)
    for name, meta in _database_cases():
        np.savez(os.path.join(HERE, name), meta=np.array(json.dumps(meta)))
    with open(os.path.join(HERE, 'db_not_npz.npz'), 'wb') as f:
        f.write(b'\x00\x01 not a database')


def main():
    for name, text in YAML.items():
        with open(os.path.join(HERE, name), 'w') as f:
            f.write(text)
    for name, line in CONTROLLERS.items():
        text = CONTROLLER_TEXT.get(name) or f'type: gain\nG: [[0, -0.8, -0.3, 0]]\n{line}\n'
        with open(os.path.join(HERE, name), 'w') as f:
            f.write(f'# BAD INPUT: {name[5:-5].replace("_", " ")}\n{text}')
    for name, text in PARAMETERS.items():
        with open(os.path.join(HERE, name), 'w') as f:
            f.write(f'# BAD INPUT: {name[7:-5]}\n{text}')
    write_binary()


if __name__ == '__main__':
    main()
