"""Files shipped with the package: the scenario and study files, and the example scripts.

In a source checkout ``scenarios`` and ``examples`` here are links to the repository's top-level
``scenarios/`` and ``examples/`` (one copy); a built wheel carries the files themselves.
"""
