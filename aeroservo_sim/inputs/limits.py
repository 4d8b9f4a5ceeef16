"""Limits on user input, each with its reason (the README's "Safety of inputs" lists them).

Every reader of a user file checks these before it allocates, so a malformed or hostile file
(a 245 MB matrix, ``/dev/zero``, a YAML "billion laughs", ``9**9**9``) ends with one line
naming the file and the field instead of a traceback, a hang or unbounded memory. Each limit
is far above what the shipped models use (the Conner model: 3 coordinates, 3 regions, 22
states, 2.7 kB; the strut-braced wing: 15 coordinates, 4 regions, 158 states, 6 kB of YAML and
100 kB of .npz) and far below what would exhaust a workstation.
"""

__all__ = ['MIB', 'MODEL_FILE_BYTES', 'CONTROLLER_FILE_BYTES', 'PARAMETER_FILE_BYTES',
           'TABLE_FILE_BYTES', 'ARRAY_BYTES', 'BAG_METADATA_BYTES', 'BAG_RECORD_BYTES',
           'DECK_FILE_BYTES', 'DECK_TOTAL_BYTES', 'INCLUDE_DEPTH', 'FEM_FILE_BYTES',
           'MATRIX_FILE_BYTES', 'SCHEDULER_TIMEOUT', 'YAML_NODES', 'YAML_DEPTH',
           'INT_DIGITS', 'EXPRESSION_CHARS', 'EXPRESSION_DEPTH', 'NAME_CHARS', 'COORDINATES',
           'REGIONS', 'LAG_ROOTS', 'RFA_ITERATIONS', 'REDUCED_FREQUENCIES', 'SPEEDS',
           'FLUTTER_SCAN_POINTS',
           'DATABASE_BYTES_PER_SPEED', 'CACHE_SPEEDS', 'CACHE_BYTES', 'DELAY_STEPS', 'STEPS',
           'RESULT_BYTES', 'MIN_DT', 'MAX_DT', 'MAX_SPEED', 'SCAN_POINTS', 'ANALYSIS_DELAY']

MIB = 1 << 20

# -- files, checked before parsing (at most limit + 1 bytes are read: /dev/zero, a pipe) --
#: A YAML model file. Reading YAML takes about 2 us per value here, so 16 MB of numbers is
#: refused by :data:`YAML_NODES` within a second; large matrices belong in an ``.npz`` file
#: next to the model (binary, shape-checked, no YAML overhead).
MODEL_FILE_BYTES = 16 * MIB
#: A controller file: the same reasoning as a model (an LQG law of order 30 is 20 kB).
CONTROLLER_FILE_BYTES = 16 * MIB
#: A ``ros__parameters`` file: the shipped one is 4 kB; 1 MB is 250 times that.
PARAMETER_FILE_BYTES = 1 * MIB
#: A tabulated GAF file (.npz, .mat, .yaml) or an ``.npz`` file of model arrays: 256 MB holds
#: 1000 reduced frequencies of a 125-coordinate table, far more than a Roger fit uses.
TABLE_FILE_BYTES = 256 * MIB
#: One array inside an .npz / .mat file, after decompression (checked from its header before
#: it is read, so a compressed "zip bomb" is refused).
ARRAY_BYTES = 256 * MIB
#: A bag's metadata.yaml (rosbag2 writes a few kB).
BAG_METADATA_BYTES = 16 * MIB
#: One record of an unfinished mcap recording read by the recovery (a chunk, after
#: decompression, or a message outside chunks): the recorder writes chunks of about 1 MB, so
#: 256 MB is far above any it writes, and the recovery holds one record at a time.
BAG_RECORD_BYTES = 256 * MIB

# -- ZAERO / Nastran import (aeroservo_sim.importers), regular files only --
#: A ZAERO deck (.inp), or a file one of its ``INCLUDE`` cards names: the shipped decks are
#: 15-18 kB; a deck of 10 000 boxes and 100 modes is a few MB. Read whole as text (about
#: twice its size in memory), so 64 MB keeps the reading of one file under 200 MB.
DECK_FILE_BYTES = 64 * MIB
#: A ZAERO deck with every file its ``INCLUDE`` cards name (each of which is held to
#: :data:`DECK_FILE_BYTES` too): a file included ten times counts ten times.
DECK_TOTAL_BYTES = 128 * MIB
#: ``INCLUDE`` inside an included file: Nastran decks nest two or three levels; deeper is a
#: loop (a file that includes itself is refused at once).
INCLUDE_DEPTH = 16
#: The modal f06 of ``ASSIGN FEM``: the eigenvector tables of 2000 grids and 50 modes are
#: about 100 MB of text (the shipped one is 180 kB).
FEM_FILE_BYTES = 256 * MIB
#: An ASCII OP4 file of ``ASSIGN MATRIX`` (the g-set stiffness): a dense 4000 x 4000 matrix
#: is 16 M values of 16 characters, 256 MB of text (the shipped 432 x 432 one is 3 MB); the
#: matrix it declares is also held to :data:`ARRAY_BYTES` before it is allocated.
MATRIX_FILE_BYTES = 256 * MIB

# -- YAML (aeroservo_sim.inputs.safeyaml) --
#: Values (scalars, lists, mappings) in one document: 250 000 take ~0.5 s and ~15 MB to read;
#: a 200-coordinate model with dense M, B and K written out in YAML has 120 000.
YAML_NODES = 250_000
#: Nesting levels of lists and mappings: a model nests 5 deep (``regions[0].K[1][2]``).
YAML_DEPTH = 64
#: Digits of an integer: 10**309 already exceeds the largest double (1.8e308), so a longer
#: integer can be no model value (Python itself refuses int() of more than 4300 digits).
INT_DIGITS = 309

# -- expressions (aeroservo_sim.inputs.expressions) --
#: Characters of one expression string: the shipped ones have at most 20.
EXPRESSION_CHARS = 1000
#: Depth of its syntax tree (nested operators and calls; a sum of n terms is n deep): the
#: evaluation recurses once per level, far below Python's limit of 1000.
EXPRESSION_DEPTH = 100

# -- model dimensions (aeroservo_sim.model.schema) --
#: Characters of the model ``name`` (shown in logs, plant_info and bags).
NAME_CHARS = 200
#: Generalized coordinates: modal models use tens; 500 keeps M, B, K at 2 MB each.
COORDINATES = 500
#: Sub-linear systems (cells or nodes of the grid of nonlinear parameters).
REGIONS = 1000
#: Roger lag roots: 4 to 8 are usual; each adds n states.
LAG_ROOTS = 32

#: Stations of a gust split along the flow (``aerodynamics.gust_stations``): three inputs and
#: (Roger) one lag state per root each.
GUST_STATIONS = 64
#: Reduced frequencies of a table or of ``rfa.n_k``: a Roger fit uses 10 to 100.
#: D-E / E-D iterations of one minimum-state fit: each costs about 30 ms on a 15-mode model;
#: ZAERO's examples ask for 100.
RFA_ITERATIONS = 1000
REDUCED_FREQUENCIES = 1000
#: Airspeeds listed in ``flight.speeds`` (built in advance): as many as the in-memory cache
#: of the run-time database holds (:data:`CACHE_SPEEDS`).
SPEEDS = 64
#: Points of ``flight.flutter_scan`` (each an eigenvalue problem).
FLUTTER_SCAN_POINTS = 100_000
#: The sub-systems of one airspeed (continuous and discrete state matrices of every region):
#: at 256 MB the database of the largest allowed model still fits in memory four times.
DATABASE_BYTES_PER_SPEED = 256 * MIB

# -- run-time database (aeroservo_sim.model.database) --
#: Airspeeds held in memory (least recently used dropped first; the file keeps what it has).
CACHE_SPEEDS = 64
#: Bytes of sub-systems held in memory (at least one airspeed is always held).
CACHE_BYTES = 1024 * MIB

# -- controllers (aeroservo_sim.engine.controllers) --
#: ``delay_steps``: 10 s at 1 kHz; a longer transport delay is no loop that can be closed.
DELAY_STEPS = 10_000

# -- command line (aeroservo_sim.cli.validators) --
#: Steps of one offline run (duration / dt): 1e8 steps take ~15 min at 10 us per step.
STEPS = 10 ** 8
#: Time histories of one offline run held in memory (states, outputs, inputs per step).
RESULT_BYTES = 4096 * MIB
#: The time step [s]: 1 us to 0.1 s (a sub-system's Taylor series and matrix exponential are
#: accurate over this range; the plant node's dt is 1e-5 to 0.1 s).
MIN_DT = 1e-6
MAX_DT = 0.1
#: Airspeed [m/s]: three times the speed of sound at sea level, beyond any subsonic
#: aeroelastic model (the matrix exponential of a sub-system overflows near 1e150 m/s).
MAX_SPEED = 1000.0
#: Points of a ``START:STOP:N`` airspeed or parameter range.
SCAN_POINTS = 100_000
#: Wall time [s] to reach a Dask scheduler (``study --scheduler``, ``--scheduler-file``):
#: the TCP connection and the scheduler's handshake (a scheduler answers within
#: milliseconds on a LAN, a second over a VPN); ``study --connect-timeout`` changes it.
SCHEDULER_TIMEOUT = 10.0
#: Loop delay [steps] of the closed-loop analysis (each adds a state per input).
ANALYSIS_DELAY = 1000
