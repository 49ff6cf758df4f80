"""The top-level keys of a ROS 2 parameter file and the nodes they address (ROS-free).

rcl applies a file's ``/ns/node:`` entry to a node by a glob over the names of
the key (``*`` one name, ``**`` any number); a key without a leading slash is
taken from the root.  ``halfcar run --params`` (`halfcar_bringup.run.param_files`)
and the nodes' warning about a file that addresses none of them
(`node_main.warn_unmatched_params`) use this one glob.
"""

from __future__ import annotations


def glob_match(pattern: list[str], names: list[str]) -> bool:
    """rcl's node-name glob: ``*`` one name, ``**`` any number of names."""
    if not pattern:
        return not names
    head, rest = pattern[0], pattern[1:]
    if head == '**':
        return any(glob_match(rest, names[k:]) for k in range(len(names) + 1))
    return bool(names) and head in ('*', names[0]) and glob_match(rest, names[1:])


def key_matches(key: str, fq_name: str) -> bool:
    """Would rcl apply the parameter-file entry `key` to the node `fq_name` (``/ns/name``)?"""
    return glob_match([p for p in str(key).split('/') if p], [p for p in fq_name.split('/') if p])
