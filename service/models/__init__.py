"""Request and response models of the API, one family per resource (FastAPI full-stack style)."""
