"""Delayed experts: the delay-free SAC teacher and the VDPO delayed expert distilled from it."""
