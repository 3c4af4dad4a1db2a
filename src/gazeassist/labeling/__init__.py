"""labeling layer (see DESIGN.md)."""
