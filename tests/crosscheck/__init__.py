"""Cross-checks of evalkit's readers against the field's own (``av2``, ``commonroad-io``), each run by ``.ci/run`` in
a venv of its own (neither can be a dependency of the project). ``write_inputs`` writes the fixtures and lists them
with the shared real sample; ``av2_side`` and ``commonroad_side`` read every input with the foreign reader and write
what it returns in the canonical form of ``tests/scenarios/recorded/test_crosscheck.py``, which compares it with what
evalkit's readers return. The foreign scripts import only their library and the standard library."""
