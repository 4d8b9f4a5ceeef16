"""The house rules of the package layout: no import cycles, no upward imports, no rclpy where
there is no ROS, no verb of the CLI importing another (read from the source, no imports).
"""
import ast
import os

import pytest

from aeroservo_sim.testing import SOURCE_ROOT

PKG = os.path.join(SOURCE_ROOT, 'aeroservo_sim')


def _modules():
    mods = {}
    for folder, _, files in os.walk(PKG):
        for f in files:
            if f.endswith('.py'):
                path = os.path.join(folder, f)
                name = os.path.relpath(path[:-3], SOURCE_ROOT).replace(os.sep, '.')
                mods[name.removesuffix('.__init__')] = path
    return mods


MODULES = _modules()


def _imports(name):
    """Every import of a module (also inside functions): package modules and top-level names
    of other packages.
    """
    path = MODULES[name]
    package = name if path.endswith('__init__.py') else name.rsplit('.', 1)[0]
    out = set()
    for node in ast.walk(ast.parse(open(path).read())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                target = '.'.join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for a in node.names:
                out.add(f'{target}.{a.name}' if f'{target}.{a.name}' in MODULES else target)
    resolved = set()
    for t in out:
        while t not in MODULES and '.' in t and t.startswith('aeroservo_sim'):
            t = t.rsplit('.', 1)[0]
        resolved.add(t)
    return resolved - {name, 'aeroservo_sim'}


GRAPH = {m: {t for t in _imports(m) if t in MODULES} for m in MODULES}
EXTERNAL = {m: {t.split('.')[0] for t in _imports(m) if t not in MODULES} for m in MODULES}
ROS = {'rclpy', 'std_msgs', 'std_srvs', 'rosgraph_msgs', 'builtin_interfaces',
       'rcl_interfaces', 'diagnostic_msgs', 'sensor_msgs', 'lifecycle_msgs', 'launch',
       'launch_ros'}


def _group(module):
    """The layer of a module: its subpackage's name, or 'base' for the root's shared names."""
    parts = module.split('.')
    if len(parts) == 1 or not MODULES[module].endswith('__init__.py') and len(parts) == 2:
        return 'base'
    return parts[1]


def test_no_import_cycles():
    seen, stack, cycles = {}, [], []

    def visit(m):
        seen[m] = 'open'
        stack.append(m)
        for t in sorted(GRAPH[m]):
            if seen.get(t) == 'open':
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in seen:
                visit(t)
        stack.pop()
        seen[m] = 'done'
    for m in sorted(GRAPH):
        if m not in seen:
            visit(m)
    assert not cycles, cycles


# The layers, bottom up: what each package may import from the package. The numerical
# core is inputs < aero < model < engine < analysis; importers and studies build on it; the ROS
# side (runtime, bags, nodes, graph) and the CLI sit on top.
_BASE = {'base', 'inputs'}
_CORE = _BASE | {'aero', 'structure', 'model', 'engine', 'analysis'}
ALLOWED = {
    'base': {'base'},
    'inputs': _BASE,
    'aero': _BASE | {'aero'},
    'structure': _BASE | {'structure'},
    'model': _BASE | {'aero', 'model'},
    'engine': _BASE | {'aero', 'model', 'engine'},
    'analysis': _CORE,
    'importers': _CORE | {'importers'},
    'study': _CORE | {'study'},
    'runtime': _CORE | {'runtime'},
    'bags': _CORE | {'runtime', 'bags'},
    'nodes': _CORE | {'runtime', 'nodes'},
    'graph': _CORE | {'runtime', 'bags', 'nodes', 'graph'},
    'cli': _CORE | {'importers', 'study', 'runtime', 'bags', 'graph', 'cli'},
    'testing': _CORE | {'runtime', 'bags', 'nodes', 'testing'},
}
#: The numerical core and the plain-Python helpers: no rclpy.
NO_ROS = ('base', 'inputs', 'aero', 'structure', 'model', 'engine', 'analysis', 'importers',
          'study',
          'runtime', 'bags')


def test_every_package_has_a_layer():
    assert {_group(m) for m in MODULES} == set(ALLOWED)


def test_the_root_holds_only_the_shared_names():
    root = {m for m in MODULES if _group(m) == 'base' and m != 'aeroservo_sim'}
    assert root == {'aeroservo_sim.defaults', 'aeroservo_sim.vocabulary'}, root


@pytest.mark.parametrize('module', sorted(MODULES))
def test_no_upward_imports(module):
    group = _group(module)
    for target in GRAPH[module]:
        tgroup = _group(target)
        assert tgroup in ALLOWED[group], f'{module} ({group}) imports {target} ({tgroup})'


@pytest.mark.parametrize('module', sorted(m for m in MODULES
                                          if _group(m) in NO_ROS
                                          or m in ('aeroservo_sim.testing',
                                                   'aeroservo_sim.cli.validators',
                                                   'aeroservo_sim.cli.common')))
def test_no_ros_outside_the_nodes(module):
    assert not EXTERNAL[module] & ROS, f'{module} imports {EXTERNAL[module] & ROS}'


def test_no_verb_imports_another():
    verbs = {m for m in MODULES if m.startswith('aeroservo_sim.cli.')
             and m.rsplit('.', 1)[1] not in ('common', 'validators', '__main__')}
    for verb in verbs:
        assert not GRAPH[verb] & verbs, f'{verb} imports {GRAPH[verb] & verbs}'
