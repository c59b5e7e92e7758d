"""Heuristics of §4-5: per-reading inputs computed before the kernel, never branches inside it."""
