"""The service's state: the planning pool and the store of recent plans."""
