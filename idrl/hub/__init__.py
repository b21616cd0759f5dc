"""Sharing datasets and experts on the Hugging Face Hub."""
