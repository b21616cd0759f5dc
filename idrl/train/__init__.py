"""Trainers (IDRL and baselines) come in later issues; they consume `idrl.data` samplers."""
