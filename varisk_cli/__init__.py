"""varisk: variable-risk policy search (Kuindersma 2012) as an experiment-management CLI."""

__version__ = "0.1.0"
