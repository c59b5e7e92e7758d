"""Devices without hardware: simulated robots that ``sonarmap record`` can record from."""
