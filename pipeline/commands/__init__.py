"""Sub-commands of the racepath CLI, one module each (see pipeline/cli.py)."""
