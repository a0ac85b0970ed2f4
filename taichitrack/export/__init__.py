"""Exporters of tracked postures to files other tools read."""
