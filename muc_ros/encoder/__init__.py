"""Single-view encoders behind one interface (see base.py)."""
