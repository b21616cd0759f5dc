"""idrl: imitation learning from delayed demonstrations.

The short public API; see README.md and docs/ for the whole picture.
"""

__version__ = "0.1.0"
