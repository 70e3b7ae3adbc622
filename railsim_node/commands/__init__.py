"""Subcommands of `railsim`; see railsim_node/cli.py."""
