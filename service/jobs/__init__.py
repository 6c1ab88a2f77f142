"""Jobs: the store (SQLAlchemy), the queue (Huey), the runners per kind and the worker process."""
