"""Tasks: stochastic systems with a horizon and named cost terms, registered by name."""
