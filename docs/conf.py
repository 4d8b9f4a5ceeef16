"""Sphinx configuration of the aeroservo_sim documentation (``make docs``).

The pages are Markdown (myst-parser); the API pages come from the code's numpydoc docstrings
(sphinx.ext.autodoc, autosummary, numpydoc). Built with warnings as errors, so a broken
internal link or cross-reference fails the build.
"""
import logging
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import aeroservo_sim  # noqa: E402
from sphinx.util import logging as sphinx_logging  # noqa: E402

_LOGGER = sphinx_logging.getLogger(__name__)

project = 'aeroservo_sim'
author = 'aeroservo_sim developers'
copyright = '2026, aeroservo_sim developers'
release = version = aeroservo_sim.__version__

extensions = [
    'myst_parser',
    'sphinx.ext.autodoc',
    'sphinx.ext.autosummary',
    'sphinx.ext.mathjax',
    'numpydoc',
]

source_suffix = {'.rst': 'restructuredtext', '.md': 'markdown'}
root_doc = 'index'
# the scripts, the benchmark JSON and the session logs live here too: they are not pages (the
# developer pages include or link them)
exclude_patterns = ['_build', '**/*.py', '*.json', '*.txt', 'figures/*.json']

# Markdown: '#section' links resolve to headings up to level 4; a link to a page or heading
# that does not exist is a warning (an error with -W), also for plain '[text](page.md)' links
myst_heading_anchors = 4
myst_all_links_external = False
myst_enable_extensions = ['colon_fence', 'deflist', 'dollarmath']
suppress_warnings = []

# API pages from the docstrings. Every module imports (the nodes too: rclpy comes with the
# ROS 2 wheels of the venv); a machine without rclpy builds the rest with it mocked.
try:
    import rclpy  # noqa: F401
    autodoc_mock_imports = []
except ImportError:
    autodoc_mock_imports = ['rclpy', 'std_msgs', 'std_srvs', 'rosgraph_msgs', 'sensor_msgs',
                            'diagnostic_msgs', 'lifecycle_msgs', 'rcl_interfaces',
                            'builtin_interfaces', 'launch', 'launch_ros']
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {'members': True, 'member-order': 'bysource', 'ignore-module-all': True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
nitpicky = False

html_theme = 'alabaster'
html_title = f'aeroservo_sim {release}'
html_static_path = []

# ``python -m aeroservo_sim.cli`` runs the command line when imported: autosummary imports every
# module it lists, so it gets a stand-in (it has nothing to document)
sys.modules.setdefault('aeroservo_sim.cli.__main__', type(sys)('aeroservo_sim.cli.__main__'))

_LITERAL = re.compile(r'(``.+?``|`[^`]+`)')
_ABSOLUTE = re.compile(r'(?<![\\|])\|([^\s|`](?:[^|`\n]*[^\s|`])?)\|(?![|_])')


def _absolute_values(app, what, name, obj, options, lines):
    """``|x|`` in a docstring's text is an absolute value, not a reST substitution."""
    for i, line in enumerate(lines):
        parts = _LITERAL.split(line)
        lines[i] = ''.join(p if j % 2 else _ABSOLUTE.sub(r'\\|\1\\|', p)
                           for j, p in enumerate(parts))


class _DocstringFormatting(logging.Filter):
    """A reST formatting slip inside a docstring is printed but does not fail the build, unless
    ``AEROSERVO_DOCS_STRICT=1``; a broken link or cross-reference in the pages always does.
    """

    seen = set()

    def filter(self, record):
        location = str(getattr(record, 'location', '') or '')
        if (getattr(record, 'type', None) == 'docutils' and 'docstring of' in location
                and record.levelno >= logging.WARNING):
            text = f'docstring formatting (not fatal): {location}: {record.getMessage()}'
            if text not in self.seen:
                self.seen.add(text)
                print(text, file=sys.stderr)
            return False
        return True


_README_LINK = re.compile(r'\]\((?!https?:|mailto:)([^)#\s]+)(?:#[^)\s]*)?\)')


def _check_readme_links(app):
    """The README is no page of the site, but its links lead into it: each must exist."""
    readme = os.path.join(ROOT, 'README.md')
    with open(readme) as f:
        for number, line in enumerate(f, 1):
            for target in _README_LINK.findall(line):
                if not os.path.exists(os.path.join(ROOT, target)):
                    _LOGGER.warning(f'README links to {target}, which does not exist',
                                    location=f'{readme}:{number}', type='readme', subtype='link')


def setup(app):
    app.connect('autodoc-process-docstring', _absolute_values, priority=100)
    app.connect('builder-inited', _check_readme_links)
    if os.environ.get('AEROSERVO_DOCS_STRICT') != '1':
        quiet = _DocstringFormatting()
        for handler in logging.getLogger('sphinx').handlers:
            handler.filters.insert(0, quiet)
