"""optim: filled in by its own issue (see ../shared/DESIGN.md section 5)."""
