"""app: the ``resetfx`` command line (commands as data) and the build job; nothing imports it."""
