"""live layer (see DESIGN.md)."""
