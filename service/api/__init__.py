"""The HTTP layer: dependencies, error documents and one router per resource (``routes/``)."""
