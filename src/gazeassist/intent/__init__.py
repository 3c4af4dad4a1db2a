"""intent layer (see DESIGN.md)."""
