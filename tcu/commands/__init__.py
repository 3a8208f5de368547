"""Subcommands of the ``tcu`` command line."""
