"""``aeroservo-sim``: the command line, a thin argparse layer over the core.

One module per verb (``flutter``, ``simulate``, ``sweep``, ``run``, ``analyze``, ``demo``,
``study``, ``import_zaero``, ``import_nastran``; ``param``, ``pause``, ``resume``, ``step``,
``reset`` talk to a running graph),
each with ``register(subparsers)`` and its command function; shared validators in
:mod:`.validators`, shared output helpers in :mod:`.common`; no verb imports another.
Bad input gives one line naming the file, field or option, and exit status 2 (no traceback).
Output files are written atomically: an error leaves no partial file.
"""
import argparse
import importlib
import sys

from ..inputs.errors import InputError

__all__ = ['main', 'build_parser', 'VERBS']

#: The verb modules, in the order of ``--help``.
VERBS = ('flutter', 'simulate', 'sweep', 'study', 'run', 'analyze', 'demo', 'import_zaero',
         'import_nastran', 'param', 'pause', 'resume', 'step', 'reset')


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit status 2): the usage is in ``--help``."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {" ".join(message.split())} (see {self.prog} '
                     '--help)\n')


def build_parser():
    p = _Parser(
        prog='aeroservo-sim',
        description='Nonlinear aeroservoelastic simulation by the discrete state-space '
                    'approach. SI units; angles in radians on the command line and in JSON, '
                    'degrees on plots.')
    sub = p.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for verb in VERBS:
        importlib.import_module(f'{__name__}.{verb}').register(sub)
    return p


def main(argv=None):
    from ..runtime import startup
    startup.mark('cli', 'main')
    parser = build_parser()
    args = parser.parse_args(argv)
    startup.mark('cli', 'parsed')
    try:
        return args.func(args)
    except InputError as exc:
        print(f'aeroservo-sim {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except MemoryError:        # a last guard: the input limits should keep this from happening
        print(f'aeroservo-sim {args.command}: error: out of memory: the input asks for more '
              'than this machine has (see the README, "Safety of inputs")', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
