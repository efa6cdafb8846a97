"""`python -m varisk_cli` is `varisk`."""

from varisk_cli.cli.app import main

main()
