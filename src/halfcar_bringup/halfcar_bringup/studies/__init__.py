"""Studies over many runs: compare, replay, sweep."""
