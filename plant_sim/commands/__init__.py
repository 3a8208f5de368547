"""Subcommands of the ``plant-sim`` command line."""
