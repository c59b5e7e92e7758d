"""Fuzzing every parser of sonarmap: targets, seeds and mutations.

A *target* (:data:`tests.fuzz.targets.TARGETS`) takes one input's bytes and hands
them to one parser; it may end in a result (checked for the invariants the
parser promises) or in a :class:`sonarmap.errors.SonarmapError` with a message.
Anything else (another exception, a hang, runaway memory) is a defect.
``tests/test_fuzz_smoke.py`` runs a few hundred deterministic inputs per target
in ``make test``; ``tests/fuzz/run.py`` (``make fuzz``) runs the full budget.
"""
