"""The outer layer: the REST service, its job queue and store, and the `wfw` command line."""
