"""Issue 27, the parts without a ROS graph: every wait bounded (a silent Dask scheduler, a law
that sleeps), bounded reads (a huge unfinished bag, decks, INCLUDE and ASSIGN MATRIX files),
models and databases that cannot lie (a forged database array), and the notice of a controller
file that imports code. The output paths checked up front are cases of the bad-option corpus
(test/data/bad/expected.json, ``options``).
"""
import importlib.util
import os
import shutil
import socket
import threading
import time
import tracemalloc

import numpy as np
import pytest

from aeroservo_sim.cli import main
from aeroservo_sim.inputs import limits
from aeroservo_sim.inputs.errors import DatabaseError
from aeroservo_sim.testing import CONNER, TEST_DATA as DATA

HAVE_DASK = (importlib.util.find_spec('distributed') is not None
             and importlib.util.find_spec('pyarrow') is not None)
SBW_DECK = os.path.join(DATA, 'zaero_nlfltr', 'case2_strut_braced_wing')


def one_error_line(err):
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith('aeroservo-sim: note:')]
    assert len(lines) == 1 and 'Traceback' not in err, err
    return lines[0]


# -- 3. every wait bounded -----------------------------------------------------------------------
class SilentServer:
    """A TCP server on 127.0.0.1 that accepts every connection and never answers; after
    ``lifetime`` seconds it closes everything (so that even a client without a bound ends).
    """

    def __init__(self, lifetime=30.0):
        self.sock = socket.socket()
        self.sock.bind(('127.0.0.1', 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.accepted = []
        self._end = time.monotonic() + lifetime
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self):
        while time.monotonic() < self._end:
            try:
                conn, _ = self.sock.accept()
            except (socket.timeout, OSError):
                continue
            self.accepted.append(conn)
        self.close()

    def close(self):
        self._end = 0
        for c in self.accepted:
            c.close()
        self.sock.close()


@pytest.mark.skipif(not HAVE_DASK, reason='needs distributed and pyarrow: pip install .[study]')
def test_a_scheduler_that_accepts_and_never_answers_ends_the_study(capsys, tmp_path):
    import yaml
    study = tmp_path / 'study.yaml'
    study.write_text(yaml.safe_dump({'name': 'silent', 'model': CONNER, 'duration': 0.1,
                                     'grid': {'speed': [10.0]}}))
    server = SilentServer()
    address = f'tcp://127.0.0.1:{server.port}'
    try:
        t0 = time.monotonic()
        code = main(['study', str(study), '--scheduler', address, '--connect-timeout', '1',
                     '--out', str(tmp_path / 'out'), '--quiet'])
        elapsed = time.monotonic() - t0
    finally:
        server.close()
    line = one_error_line(capsys.readouterr().err)
    assert code == 2
    assert address in line and 'cannot reach the Dask scheduler within 1 s' in line, line
    assert server.accepted                        # it did connect: the handshake was the wait
    assert elapsed < 20, elapsed              # bounded by --connect-timeout (twice), not forever


def test_a_law_that_sleeps_past_the_step_timeout_ends_the_run(capsys, monkeypatch):
    monkeypatch.syspath_prepend(DATA)
    t0 = time.monotonic()
    code = main(['simulate', '--model', CONNER, '--speed', '10', '--duration', '0.1',
                 '--controller', 'user_law:Sleepy', '--law-timeout', '0.2'])
    elapsed = time.monotonic() - t0
    line = one_error_line(capsys.readouterr().err)
    assert code == 1
    assert ('the control law user_law:Sleepy failed at step 3, t = 0.003 s: LawTimeout: '
            'step() ran longer than the step timeout of 0.2 s') in line
    assert 'user_law.py' in line and 'time.sleep' in line    # where the law was
    assert elapsed < 30, elapsed                  # not the law's 60 s


def test_the_step_timeout_keeps_an_outer_alarm_and_costs_little(monkeypatch):
    import signal
    from aeroservo_sim.engine.controllers import TimedLaw, ZeroController, step_law
    fired = []
    old = signal.signal(signal.SIGALRM, lambda *a: fired.append(1))
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        law = TimedLaw(ZeroController(4, 1), 0.05)
        t0 = time.perf_counter()
        for k in range(2000):
            step_law(law, k * 1e-3, np.zeros(4), 1, k)
        per_step = (time.perf_counter() - t0) / 2000
        remaining, _ = signal.getitimer(signal.ITIMER_REAL)
        assert 0 < remaining < 0.3                     # the outer timer is still running
        time.sleep(remaining + 0.05)
        assert fired == [1]                            # ... and fired with its own handler
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert per_step < 1e-2, per_step          # a 1 ms step's budget ten times: bench/ measures it


# -- 5. bounded reads ----------------------------------------------------------------------------
def _sparse(path, size, head=b''):
    with open(path, 'wb') as f:
        f.write(head)
        f.truncate(size)


@pytest.mark.parametrize('head, needle', [
    (b'', 'not an mcap file (no magic)'),
    (b'\x89MCAP0\r\n', 'no mcap record at byte 8 (opcode 0x00)'),
    (b'\x89MCAP0\r\n\x01' + (3 << 30).to_bytes(8, 'little'), 'claims 3221225472 bytes'),
])
def test_a_huge_unfinished_bag_fails_fast_in_bounded_memory(capsys, tmp_path, head, needle):
    bag = tmp_path / 'bag'
    bag.mkdir()
    _sparse(bag / 'bag_0.mcap', 4 << 30, head)          # 4 GB on paper, nothing on disk
    tracemalloc.start()
    try:
        code = main(['analyze', str(bag)])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    line = one_error_line(capsys.readouterr().err)
    assert code == 2
    assert str(bag / 'bag_0.mcap') in line and 'cannot recover the recording' in line
    assert needle in line, line
    assert peak < 64 * limits.MIB, peak                 # read whole: 4 GB
    assert sorted(os.listdir(bag)) == ['bag_0.mcap']    # nothing written, nothing renamed


def test_the_streamed_recovery_keeps_every_message(tmp_path):
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from aeroservo_sim.bags.recovery import recover_bag
    typestore = get_typestore(Stores.ROS2_KILTED)
    String = typestore.types['std_msgs/msg/String']
    bag = tmp_path / 'bag'
    writer = Writer(bag, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = [writer.add_connection(t, String.__msgtype__, typestore=typestore)
             for t in ('/a', '/b')]
    for i in range(3000):                               # several chunks
        writer.write(conns[i % 2], 1000 * i,
                     typestore.serialize_cdr(String(data=f'message {i} ' + 'x' * 300),
                                             String.__msgtype__))
    writer.close()
    os.unlink(bag / 'metadata.yaml')                    # as a killed recorder leaves it
    summary = recover_bag(bag)
    assert summary['messages'] == 3000 and summary['storage'] == 'mcap'
    assert summary['end_time_s'] == pytest.approx(2999e-6)
    with Reader(bag) as reader:
        got = [(c.topic, t, typestore.deserialize_cdr(d, c.msgtype).data)
               for c, t, d in reader.messages()]
    assert len(got) == 3000
    assert got[7] == ('/b', 7000, 'message 7 ' + 'x' * 300)


def _deck(tmp_path, include=None, matrix=None):
    """The strut-braced wing's deck in ``tmp_path``, with an INCLUDE card after BEGIN BULK
    or its first ASSIGN MATRIX file replaced; returns (path, the INCLUDE's line number).
    """
    for name in os.listdir(SBW_DECK):
        shutil.copy(os.path.join(SBW_DECK, name), tmp_path / name)
    lines = (tmp_path / 'strutwing.inp').read_text().splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith('BEGIN BULK')) + 1
    if include is not None:
        lines.insert(at, f'INCLUDE {include}')
    if matrix is not None:
        i = next(i for i, ln in enumerate(lines) if ln.upper().startswith('ASSIGN MATRIX'))
        file = lines[i].split('=')[1].split(',')[0].strip()
        lines[i] = lines[i].replace(file, matrix)
    deck = tmp_path / 'deck.inp'
    deck.write_text('\n'.join(lines) + '\n')
    return str(deck), at + 1


@pytest.mark.parametrize('include, needle', [
    ('/etc/passwd', "/etc/passwd: line 1: cannot read the card name"),
    ('../../', "cannot include '../../': cannot read the included file (it is a folder)"),
    ('/dev/zero', "cannot include '/dev/zero': cannot read the included file: not a regular "
                  'file'),
    ("'missing.bdf'", "cannot include 'missing.bdf': cannot read the included file (No such "
                      'file'),
    ('deck.inp', "'deck.inp' includes itself"),
])
def test_an_include_that_cannot_be_read_names_the_card_and_line(tmp_path, include, needle):
    from aeroservo_sim.importers.bulk import BulkError
    from aeroservo_sim.importers.zaero import read_deck
    deck, line = _deck(tmp_path, include=include)
    with pytest.raises(BulkError) as exc:
        read_deck(deck)
    assert str(exc.value).startswith(f'{deck}: INCLUDE (line {line}): '), exc.value
    assert needle in str(exc.value)


def test_an_include_is_read_in_place(tmp_path):
    from aeroservo_sim.importers.zaero import read_deck
    whole = read_deck(os.path.join(SBW_DECK, 'strutwing.inp'))
    deck, _ = _deck(tmp_path)
    lines = open(deck).read().splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith('BEGIN BULK')) + 1
    os.makedirs(tmp_path / 'parts')
    (tmp_path / 'parts' / 'bulk.bdf').write_text('\n'.join(lines[at:]) + '\n')
    (tmp_path / 'split.inp').write_text('\n'.join(lines[:at] + ["INCLUDE 'parts/bulk.bdf'"])
                                        + '\n')
    split = read_deck(str(tmp_path / 'split.inp'))
    assert [(c.name, c.fields) for c in split.cards] == [(c.name, c.fields)
                                                         for c in whole.cards]
    assert split.cards[0].source == str(tmp_path / 'parts' / 'bulk.bdf')


@pytest.mark.parametrize('what, needle', [
    ('deck', 'the ZAERO deck is larger than 64 MB'),
    ('include', 'the included file is larger than 64 MB'),
    ('matrix_device', 'cannot read the OP4 matrix file: not a regular file'),
    ('matrix_huge', 'the OP4 matrix file is larger than 256 MB'),
])
def test_decks_included_files_and_matrices_are_bounded(capsys, tmp_path, what, needle):
    deck, _ = _deck(tmp_path, include='big.bdf' if what == 'include' else None,
                    matrix={'matrix_device': '/dev/zero',
                            'matrix_huge': 'huge.kgg'}.get(what))
    if what == 'deck':
        _sparse(deck, limits.DECK_FILE_BYTES + 1, open(deck, 'rb').read())
    _sparse(tmp_path / 'big.bdf', limits.DECK_FILE_BYTES + 1)
    _sparse(tmp_path / 'huge.kgg', limits.MATRIX_FILE_BYTES + 1)
    tracemalloc.start()
    try:
        code = main(['import-zaero', deck, '-o', str(tmp_path / 'model')])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    line = one_error_line(capsys.readouterr().err)
    assert code == 2 and needle in line, line
    assert peak < 64 * limits.MIB, peak
    assert not (tmp_path / 'model').exists()


def test_an_op4_header_declaring_a_huge_matrix_is_refused_before_it_is_allocated(tmp_path):
    from aeroservo_sim.importers.bulk import BulkError
    from aeroservo_sim.importers.nastran import read_op4
    path = tmp_path / 'huge.op4'
    path.write_text(f'{100000:8d}{100000:8d}{1:8d}{2:8d}KGG     1P,5E16.9\n')
    with pytest.raises(BulkError, match=r'KGG header: declares a 100000 x 100000 matrix'):
        read_op4(str(path))


# -- 8. models and caches that cannot lie --------------------------------------------------------
def test_a_forged_database_array_is_refused_against_its_digest(conner, tmp_path):
    from aeroservo_sim.model.database import RuntimeDatabase
    path = str(tmp_path / 'db.npz')
    RuntimeDatabase.open(path, conner, 1e-3)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays['s0_Ad'] = arrays['s0_Ad'].copy()
    arrays['s0_Ad'][0, 0, 0] = np.nan                   # the metadata left as it was
    forged = str(tmp_path / 'forged.npz')
    np.savez(forged, **arrays)
    with pytest.raises(DatabaseError, match=r'forged.npz: meta.digests\[0\]: the arrays do not '
                                            r'match the digest .*s0_Ad holds NaN or Inf'):
        RuntimeDatabase.load(forged, conner, 1e-3, strict=True)
    db = RuntimeDatabase.load(forged, conner, 1e-3)       # not strict: built afresh
    assert db.rebuilt and np.all(np.isfinite(db.get(conner.speeds[0]).Ad))
    # a change that keeps the values finite is caught too
    arrays['s0_Ad'][0, 0, 0] = 0.5
    np.savez(forged, **arrays)
    with pytest.raises(DatabaseError, match=r'meta.digests\[0\]'):
        RuntimeDatabase.load(forged, conner, 1e-3, strict=True)
    # the file as written loads
    assert RuntimeDatabase.load(path, conner, 1e-3, strict=True).speeds == conner.speeds


def test_a_nearly_symmetric_stiffness_is_accepted_and_a_region_k_checked(conner):
    import copy
    import yaml
    from aeroservo_sim.inputs.errors import ModelError
    from aeroservo_sim.model.schema import model_from_dict
    data = yaml.safe_load(open(CONNER))
    ok = copy.deepcopy(data)
    ok['structure']['K'][0][1] = 1e-3                   # 4e-7 of the largest entry
    model_from_dict(ok, os.path.dirname(CONNER))
    bad = copy.deepcopy(data)
    bad['regions'][1]['K'][1][0] = 5.0
    with pytest.raises(ModelError, match=r'regions\[1\].K: stiffness matrix must be symmetric'):
        model_from_dict(bad, os.path.dirname(CONNER))


# -- 9. who may run code -------------------------------------------------------------------------
def test_a_controller_file_naming_a_class_announces_the_import_first(capsys, tmp_path):
    law = tmp_path / 'announced_law.py'
    law.write_text('import sys\nprint("module code ran", file=sys.stderr)\n'
                   'class Law:\n    def __init__(self, n_outputs, n_inputs, dt):\n'
                   '        self.n = n_inputs\n    def reset(self):\n        pass\n'
                   '    def step(self, t, y):\n        return [0.0] * self.n\n')
    ctrl = tmp_path / 'ctrl.yaml'
    ctrl.write_text('type: class\nclass: announced_law:Law\n')
    code = main(['simulate', '--model', CONNER, '--speed', '10', '--duration', '0.01',
                 '--controller', str(ctrl)])
    err = capsys.readouterr().err.splitlines()
    assert code == 0
    assert err[0] == (f'aeroservo-sim: note: the controller file {ctrl} imports module '
                      f"'announced_law' ({law}) and runs its class Law: a controller file "
                      'that names a class runs code; load only files you trust')
    assert err[1] == 'module code ran'                  # the notice came before the code
