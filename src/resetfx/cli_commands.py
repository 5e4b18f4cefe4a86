"""Pipeline subcommands registered with :mod:`resetfx.cli` (generate, verify, build, reproduce, ...)."""
