"""Sub-commands of ``mixed-coord`` (see :mod:`mixed_coord.cli`)."""
