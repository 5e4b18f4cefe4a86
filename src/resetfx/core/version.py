"""The resetfx version: one constant, stamped into manifests, reports and generated headers."""

#: the package version (also ``resetfx.__version__``; pyproject.toml holds the same string)
VERSION = "0.1.0"
