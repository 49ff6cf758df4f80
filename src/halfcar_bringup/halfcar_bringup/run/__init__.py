"""The run path: RunSpec, the embedded graph loop, run() and its result."""
