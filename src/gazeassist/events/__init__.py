"""events layer (see DESIGN.md)."""
