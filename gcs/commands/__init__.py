"""Sub-commands of the ``gcs`` command line, one module per command."""
