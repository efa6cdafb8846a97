"""Moved to `varisk_cli.modelling` (issue 13): re-exported here for code written against the old path."""

from varisk_cli.modelling import *  # noqa: F403
from varisk_cli.modelling import __all__  # noqa: F401
