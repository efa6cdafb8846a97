"""Policy parameterizations: map a parameter vector θ (physical units) to controls."""
