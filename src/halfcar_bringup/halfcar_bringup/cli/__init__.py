"""The ``halfcar`` command line: parsing and commands only."""
