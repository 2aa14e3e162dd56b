"""Job modules: one per kind of run (see ``workflows.registry``)."""
