"""Metrics of a run (SPEC section 7): definitions and the streaming accumulator."""
