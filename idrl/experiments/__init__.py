"""Experiments: archiving finished runs as result files, and reporting them beside the paper."""
