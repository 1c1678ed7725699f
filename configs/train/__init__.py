"""Packaged training configs (YAML)."""
