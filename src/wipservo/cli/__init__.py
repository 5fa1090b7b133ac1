"""The ``wipservo`` command-line interface."""
