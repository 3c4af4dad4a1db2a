"""assist layer (see DESIGN.md)."""
