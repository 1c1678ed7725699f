"""formation-marl subpackage."""
