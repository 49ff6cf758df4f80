"""``python -m halfcar_bringup.cli``: the ``halfcar`` command."""

from halfcar_bringup.cli.launch import entry

if __name__ == "__main__":
    entry()
