"""Every ZAERO example deck of the pyNastran repository (``test/data/zaero_examples``, inputs
only; HA145E and the strut-braced wing with their files in their own folders): each imports,
or ``import-zaero`` stops with one line naming the card and the line that is not supported
(exit 2, no traceback), before it reads the deck's modal or matrix files.
"""
import os

import pytest

from aeroservo_sim.cli import main

DATA = os.path.join(os.path.dirname(__file__), 'data')
EXAMPLES = os.path.join(DATA, 'zaero_examples')
BODY = 'BODY7 is not supported by this importer (bodies'
SPLINE0 = ('SPLINE0 is not supported by this importer (SPLINE1, SPLINE2, SPLINE3, '
           'ATTACH)')
NEGATIVE_K = 'the reduced frequencies must be >= 0 and increasing, got'
SUPERSONIC = 'is not subsonic: the doublet-lattice method is for 0 <= M < 1'
TRANSONIC = 'is not supported by this importer (transonic aerodynamics'
CHORDS = 'non-uniform chordwise divisions (LRCHD/LTCHD) are not supported'

#: deck -> None (imports) or (card and line, what the line says); a card the deck lacks has
#: no line ('')
SWEEP = {
    'ase/case1/cropase.inp': ('BODY7 (line 66)', BODY),
    'ase/case2/gafa.inp': ('CAERO7 (line 118) field 14', CHORDS),
    'flutter/case1/ha145e.inp': None,
    'flutter/case2/crop.inp': ('BODY7 (line 66)', BODY),
    'flutter/case3/ha145fb.inp': ('MKAEROZ (line 43)', 'Mach 1.3 ' + SUPERSONIC),
    'flutter/case4/ha145g.inp': ('MKAEROZ (line 43)', 'Mach 3 ' + SUPERSONIC),
    'flutter/case5/f16ma41.inp': ('CAERO7 (line 118) field 4', 'only ACOORD = 0 (basic)'),
    'flutter/case6/agard_trim.inp': ('INPCFD (line 44)', 'INPCFD ' + TRANSONIC),
    'flutter/case6/agardztran.inp': ('CELLWNG (line 131)', 'CELLWNG ' + TRANSONIC),
    'flutter/case7/agardztaw.inp': ('WT2AJJ (line 74)', 'WT2AJJ is not supported by this '
                                    'importer (aerodynamic corrections are not applied)'),
    # (read: its FORM=FREE modal file is not among the inputs vendored here; the deck itself
    # imports from test/data/zaero_kussner, test_zaero_kussner)
    'gloads/case1/kussner.inp': ('ASSIGN FEM=kussner.fre', "'kussner.fre' does not exist"),
    'gloads/case2/gbj_dgust.inp': ('CAERO7 (line 69) field 14', CHORDS),
    'gloads/case3/gbj_cgust.inp': ('CAERO7 (line 57) field 14', CHORDS),
    'gloads/case4/cgust_md.inp': ('SPLINE0 (line 63)', SPLINE0),
    'gloads/case4/cgust_sof.inp': ('SPLINE0 (line 45)', SPLINE0),
    'mloads/case1/m144open.inp': ('MKAEROZ (line 311) field 10', NEGATIVE_K),
    'mloads/case2/m144_trim.inp': ('', 'the deck has no FIXMDEN card'),
    'mloads/case2/m144clos.inp': ('MKAEROZ (line 206) field 10', NEGATIVE_K),
    'nlfltr/case1/freeplay.inp': ('CPFACT (line 251) field 6',
                                  "only the FEM and GUST forms are read, got 'AESURFZ'"),
    'nlfltr/case2/strutwing.inp': None,
    'nlfltr/case3/foldwing.inp': ('MKAEROZ (line 309) field 10', NEGATIVE_K),
    'trim/case1/ha144d.inp': ('', 'the deck has no FIXMDEN card'),
}
#: decks vendored with their files in folders of their own
ELSEWHERE = {'flutter/case1/ha145e.inp': os.path.join(DATA, 'zaero_ha145e', 'ha145e.inp'),
             'nlfltr/case2/strutwing.inp': os.path.join(
                 DATA, 'zaero_nlfltr', 'case2_strut_braced_wing', 'strutwing.inp')}


def test_the_sweep_covers_every_vendored_deck():
    found = {os.path.relpath(os.path.join(d, f), EXAMPLES).replace(os.sep, '/')
             for d, _, files in os.walk(EXAMPLES) for f in files if f.endswith('.inp')}
    assert found | set(ELSEWHERE) == set(SWEEP)
    assert all(os.path.exists(p) for p in ELSEWHERE.values())


@pytest.mark.parametrize('deck', [
    pytest.param(d, marks=pytest.mark.slow) if d.startswith('nlfltr/case2') else d
    for d in SWEEP])
def test_each_deck_imports_or_names_its_unsupported_card(deck, tmp_path, capsys):
    path = ELSEWHERE.get(deck, os.path.join(EXAMPLES, deck))
    code = main(['import-zaero', path, '-o', str(tmp_path / 'out')])
    err = capsys.readouterr().err
    expected = SWEEP[deck]
    if expected is None:
        assert code == 0, err
        assert (tmp_path / 'out' / 'arrays.npz').exists()
        return
    where, what = expected
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and 'Traceback' not in err
    head = f'{path}: {where}' if where else f'{path}:'
    assert f'{head} ' in lines[0] or f'{head}:' in lines[0], lines[0]
    assert what in lines[0]
    assert not (tmp_path / 'out').exists()
