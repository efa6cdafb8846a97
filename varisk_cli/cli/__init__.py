"""The typer CLI: one module per command, thin wiring from arguments to library calls."""
