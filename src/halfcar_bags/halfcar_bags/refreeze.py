"""Regenerate `halfcar_bags.frozen` from rosbags: ``python -m halfcar_bags.refreeze``.

Run it when a frozen table must follow a change (a topic, its joint names or fields,
another rosbags or Jazzy definition); tests/test_bag_wire.py fails until it is run and
names this command. `render` writes the whole module, so frozen.py holds data only and
imports nothing of the project.
"""

from __future__ import annotations

from pathlib import Path

from halfcar_bags import frozen
from halfcar_bags.messages import TOPICS, reference_definition, sentinel_payload

HEAD = '''"""What the bag writer needs of rosbags, frozen: the topics' definitions and payloads.

Building rosbags' Jazzy typestore costs 0.1-0.3 s per process, most of a recorded run's bag
set-up, and the writer needs only two message definitions (with their RIHS01 hashes) and one
sentinel payload per topic (`halfcar_plant.wire.sentinel_payload`, the bytes
`halfcar_bags.messages.TopicLayout` reads its layout from). Both tables are rosbags' own
output, written by ``python -m halfcar_bags.refreeze`` (do not edit by hand);
tests/test_bag_wire.py checks them against rosbags, byte for byte. Types and topics not in
them go through rosbags as before.
"""

from __future__ import annotations
'''


def _pieces(text: str, width: int) -> list[str]:
    out = []
    for line in text.splitlines(keepends=True):
        out.extend(line[i:i + width] for i in range(0, len(line), width))
    return out


def render() -> str:
    """The source of `halfcar_bags.frozen` with both tables computed again through rosbags."""
    lines = ['DEFINITIONS: dict[str, tuple[str, str]] = {']
    for msgtype in sorted(set(TOPICS.values())):
        msgdef, type_hash = reference_definition(msgtype)
        lines.append(f'    {msgtype!r}: (')
        lines.extend(f'        {p!r}' for p in _pieces(msgdef, 72))
        lines.append(f'        , {type_hash!r}),')
    lines += ['}', '"""msgtype -> (full ros2msg definition, RIHS01 type hash)"""', '',
              'SENTINEL_PAYLOADS: dict[str, bytes] = {']
    for topic in TOPICS:
        hx = sentinel_payload(topic).hex()
        lines.append(f'    {topic!r}: bytes.fromhex(')
        lines.extend(f'        {hx[i:i + 80]!r}' for i in range(0, len(hx), 80))
        lines.append('    ),')
    lines += ['}', '"""topic -> CDR payload of `halfcar_plant.wire.SENTINEL_STAMP` and the '
              'sentinels"""']
    return HEAD + '\n' + '\n'.join(lines) + '\n'


def main() -> None:
    """Write `render` over frozen.py."""
    Path(frozen.__file__).write_text(render())


if __name__ == '__main__':
    main()
