"""Hybrid control unit of the paper (section 3, Fig. 10-12, Table 3)."""

from .hcu import MODE_LABELS, MODES, HybridControlUnit

__all__ = ["MODES", "MODE_LABELS", "HybridControlUnit"]
