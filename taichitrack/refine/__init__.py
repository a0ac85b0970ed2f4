"""Batch refinement of a tracked trajectory (``track --refine``, docs/method.md)."""
