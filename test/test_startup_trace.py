"""The start-up trace of ``bench/start.py`` (:mod:`aeroservo_sim.runtime.startup`): off
without its variable, one line per mark with it, and the first-call wrapper that marks once and
leaves the method as it was.
"""
from aeroservo_sim.runtime import startup


class _Sim:
    def __init__(self):
        self.calls = 0

    def step_outputs(self, u):
        self.calls += 1
        return u + 1


def test_marks_nothing_without_the_variable(tmp_path, monkeypatch):
    monkeypatch.delenv(startup.ENV, raising=False)
    startup.mark('plant', 'first step')
    sim = _Sim()
    startup.mark_first_call(sim, 'step_outputs', 'plant', 'first step')
    assert 'step_outputs' not in vars(sim)          # no wrapper at all
    assert list(tmp_path.iterdir()) == []


def test_marks_in_order_and_the_first_call_once(tmp_path, monkeypatch):
    trace = tmp_path / 'trace.txt'
    monkeypatch.setenv(startup.ENV, str(trace))
    startup.mark('launcher', 'spawned plant_node 123')
    sim = _Sim()
    startup.mark_first_call(sim, 'step_outputs', 'plant', 'first step')
    kept = sim.step_outputs                          # a caller that kept the wrapper
    assert sim.step_outputs(1) == 2
    assert 'step_outputs' not in vars(sim)          # the method itself again
    assert kept(2) == 3 and sim.step_outputs(3) == 4 and sim.calls == 3
    rows = startup.read(trace)
    assert [(who, what) for _, _, who, what in rows] == [
        ('launcher', 'spawned plant_node 123'), ('plant', 'first step')]
    assert rows[0][0] <= rows[1][0]
    assert startup.read(tmp_path / 'none.txt') == []
