"""racepath pipeline layer (see docs/architecture.md)."""
