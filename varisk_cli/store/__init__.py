"""The run store: one folder per run, entry point ``run.h5`` (see schema.py for the layout)."""
