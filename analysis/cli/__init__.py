"""The command line: one module per command, registered explicitly in :mod:`analysis.cli.main`."""
