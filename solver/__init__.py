"""Temporary placeholder (the solver package API is written elsewhere and replaces this)."""
