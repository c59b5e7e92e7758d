"""sonarmap: certainty grids from sonar range readings.

An implementation of "Statistical Approach to Range-Data Fusion and Interpretation"
(the seed paper): beam models (§3), integration by probability addition (§2.1) or
Bayes (§2.2), and decision making (§2).  The command line is a thin layer over
:func:`sonarmap.fuse.fuse`.
"""

__version__ = "0.1.0"
