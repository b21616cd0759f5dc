"""Delayed-demonstration datasets: the format, the atomic Minari writer, the loader and samplers."""
