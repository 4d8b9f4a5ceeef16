"""Reading what a user gives: bounded, validated input with errors that name the file and field.

Everything a person or another program hands to aeroservo_sim enters through here, once: the one
YAML reader, the array readers for ``.npz`` and ``.mat``, the field reader of parsed files, the
safe arithmetic of model expressions, the limits with their reasons, and the error types.

Modules
-------
errors
    ``InputError`` and its kinds (``ModelError``, ``DatabaseError``): one line naming the thing.
limits
    Every size, depth and count limit on user input, each with its reason.
safeyaml
    One YAML reader for models, controllers, parameter files, tables and bag metadata.
safearrays
    ``.npz`` / ``.mat`` arrays: header first, then the data.
fields
    :class:`fields.FieldReader`: keys, numbers, expressions, whole numbers, text.
expressions
    Safe arithmetic expressions (``2*pi*10``) for model files.

Entry point: :class:`fields.FieldReader` for a new file format; :func:`safeyaml.load_file`
for its text.
"""
