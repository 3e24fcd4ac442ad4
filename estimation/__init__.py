"""racepath estimation layer (see docs/architecture.md)."""
