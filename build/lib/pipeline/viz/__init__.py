"""Visualisation: Rerun recordings and matplotlib figures (PNG/SVG). No scheduler or CLI library."""
