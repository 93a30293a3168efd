"""Subcommands of `reap`, one module per chapter."""
