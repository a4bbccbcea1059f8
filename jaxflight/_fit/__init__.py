"""Subpackage; public names are re-exported from `jaxflight/__init__.py`."""
