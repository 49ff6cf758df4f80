"""Read any halfcar bag chunk by chunk into compact `RunData` blocks.

`iter_blocks` scans the MCAP file forward (`scan.McapScan`), decodes the
payloads of each chunk with numpy where they have this project's fixed
layout (`messages.TopicLayout`) and message by message through rosbags
where they do not (another writer's frame or joint order), aligns the seven
topics on header.stamp and yields the stamps that every topic has reached.
Memory is that of one chunk plus the stamps still waiting for a topic, so a
600 s bag reads in the memory of a 10 s one. Bags of ``ros2 bag record``
(other order, extra topics, gaps, duplicates) read too.

Every problem is one line: a `BagError` (a ValueError) for a bag that
cannot be read (no bag, malformed metadata.yaml, not MCAP, a wrong type on
a SPEC topic, stamps that go backwards or never change), a `BagWarning` for
one read in part (damage with its byte offset, dropped stamps, duplicates).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import yaml

from halfcar_bags.decode import Aligner, decode, run_data
from halfcar_bags.messages import TOPICS, BagError, BagWarning, StepLayout, n_values, typestore
from halfcar_bags.scan import McapScan
from halfcar_plant.rundata import RunData

__all__ = ['iter_blocks', 'read_bag', 'read_metadata', 'iter_messages', 'bag_files',
           'BagError', 'BagWarning']

_MAX_YAML = 16 << 20
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)  # libyaml when there


def _load_metadata(meta: Path) -> dict:
    try:
        if meta.stat().st_size > _MAX_YAML:
            raise BagError(f'{meta}: malformed metadata.yaml: larger than 16 MiB')
        info = yaml.load(meta.read_text(), Loader=_LOADER)
    except (yaml.YAMLError, UnicodeDecodeError, RecursionError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BagError(f'{meta}: malformed metadata.yaml ({first})') from None
    except OSError as exc:
        raise BagError(f'{meta}: cannot read: {exc.strerror}') from None
    info = info.get('rosbag2_bagfile_information') if isinstance(info, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{meta}: malformed metadata.yaml (no rosbag2_bagfile_information)')
    files = info.get('relative_file_paths')
    if not isinstance(files, list) or not all(isinstance(p, str) for p in files):
        raise BagError(f'{meta}: malformed metadata.yaml (relative_file_paths is not a list '
                       'of file names)')
    if info.get('storage_identifier', 'mcap') != 'mcap':
        raise BagError(f'{meta}: storage {info.get("storage_identifier")!r} is not supported '
                       '(only mcap)')
    custom = info.get('custom_data')
    if custom is not None and not (isinstance(custom, dict) and all(
            isinstance(k, str) and isinstance(v, str) for k, v in custom.items())):
        raise BagError(f'{meta}: malformed metadata.yaml (custom_data is not a map of strings)')
    return info


def bag_files(path) -> tuple[list[Path], dict | None]:
    """The MCAP files of bag `path` (directory or one ``.mcap``) and its metadata, if any."""
    path = Path(path)
    if path.is_file():
        return [path], None
    if not path.is_dir():
        raise BagError(f'{path}: no such bag')
    meta = path / 'metadata.yaml'
    if meta.exists():
        info = _load_metadata(meta)
        files = [path / p for p in info['relative_file_paths']]
        for f in files:
            if Path(f.name) != Path(f.relative_to(path)) or not f.is_file():
                raise BagError(f'{meta}: lists {f.relative_to(path)}, which is not a file of '
                               'the bag')
        if not files:
            raise BagError(f'{meta}: malformed metadata.yaml (no files listed)')
        return files, info
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagError(f'{path}: not a bag (no metadata.yaml and no .mcap file)')
    return files, None


def _detect_namespace(topics, namespace: str | None, where: str) -> str:
    found: dict[str, set[str]] = {}
    for name in topics:
        for rel in TOPICS:
            if name == '/' + rel or name.endswith('/' + rel):
                found.setdefault(name[:len(name) - len(rel) - 1] or '/', set()).add(rel)
    if namespace is not None:
        ns = '/' + namespace.strip('/')
        if ns not in found:
            raise BagError(f'{where}: no halfcar topics under namespace {ns!r} '
                           f'(found: {sorted(found) or "none"})')
        return ns
    complete = [ns for ns, rels in found.items() if len(rels) == len(TOPICS)]
    if len(complete) == 1:
        return complete[0]
    if not complete:
        best = max(found.items(), key=lambda kv: len(kv[1]), default=('', set()))
        missing = sorted(set(TOPICS) - best[1])
        raise BagError(f'{where}: bag lacks halfcar topics {missing} '
                       f'(namespace {best[0] or "none found"!r})')
    raise BagError(f'{where}: several halfcar namespaces in the bag: {sorted(complete)}; '
                   'pass namespace')


def _damage_line(file: Path, scan: McapScan) -> str:
    parts = [f'byte {off}: {what}' for off, what in scan.damage[:3]]
    more = f'; and {len(scan.damage) - 3} more' if len(scan.damage) > 3 else ''
    return f'{file}: damaged: {"; ".join(parts)}{more}'


def iter_blocks(path, namespace: str | None = None) -> Iterator[RunData]:
    """Blocks of a halfcar bag, in time order, one per MCAP chunk or so.

    Parameters
    ----------
    path : str or Path
        Bag directory (or one ``.mcap`` file).
    namespace : str, optional
        Topic namespace, e.g. ``/halfcar``; detected from the topic names when None.

    Yields
    ------
    RunData
        Samples at the stamps all seven topics have, ``t`` = stamp / 1e9 [s];
        a stamp that lacks a topic is dropped (a `BagWarning` counts them).

    Raises
    ------
    BagError
        One line naming the file and what is wrong.
    """
    files, info = bag_files(path)
    for file in files:
        yield from _iter_file(file, namespace, info)


def _iter_file(file: Path, namespace, info) -> Iterator[RunData]:
    scan = McapScan(file)
    where = str(file)
    align = Aligner(where)
    chosen: dict[int, str] | None = None
    waiting: list = []  # chunks read before the namespace is known (a killed foreign bag)
    steps: dict = {}

    def choose() -> dict[int, str] | None:
        topics = {ch['topic'] for ch in scan.channels.values()}
        try:
            ns = _detect_namespace(topics, namespace, where)
        except BagError:
            return None
        prefix = ns.rstrip('/') + '/'
        out = {}
        for cid, ch in scan.channels.items():
            rel = ch['topic'][len(prefix):] if ch['topic'].startswith(prefix) else None
            if rel in TOPICS:
                name = scan.schemas.get(ch['schema_id'], ('?',))[0]
                if name != TOPICS[rel]:
                    raise BagError(f'{where}: topic {ch["topic"]} has type {name!r}, SPEC '
                                   f'section 2 says {TOPICS[rel]}')
                out[cid] = rel
        return out

    def feed(chunk) -> RunData | None:
        if len(chosen) == len(TOPICS) and chunk.messages.keys() == chosen.keys():
            key = tuple(sorted(chosen.items()))
            if key not in steps:
                steps[key] = StepLayout({rel: cid for cid, rel in chosen.items()})
            got = steps[key].read(chunk.data)
            if got is not None:
                return align.add_steps(*got)
        decoded: dict = {}
        for cid, rel in chosen.items():
            rec = chunk.messages.get(cid)
            if rec is not None and len(rec):
                s, v = decode(rel, chunk.data, rec, chunk.lengths[cid], scan, chunk.offset)
                if rel in decoded:  # one topic on several channels
                    s0, v0 = decoded[rel]
                    order = np.argsort(np.concatenate((s0, s)), kind='stable')
                    s, v = np.concatenate((s0, s))[order], np.concatenate((v0, v))[order]
                decoded[rel] = (s, v)
        return align.add_chunk(decoded)

    try:
        for chunk in scan.chunks():
            if chosen is None:
                chosen = choose()
                if chosen is None:
                    waiting.append(chunk)
                    continue
                for old in waiting:
                    block = feed(old)
                    if block is not None:
                        yield block
                waiting.clear()
            block = feed(chunk)
            if block is not None:
                yield block
        if chosen is None:
            chosen = choose()
            if chosen is None:
                topics = {ch['topic'] for ch in scan.channels.values()}
                try:
                    _detect_namespace(topics, namespace, where)
                except BagError as err:
                    extra = f' ({_damage_line(file, scan)})' if scan.damage else ''
                    raise BagError(f'{err}{extra}') from None
            for old in waiting:
                block = feed(old)
                if block is not None:
                    yield block
        block = align.take(final=True)
        if block is not None:
            yield block
        align.check_final()
    finally:
        if scan.damage:
            warnings.warn(_damage_line(file, scan), BagWarning, stacklevel=3)
    if not scan.closed and not scan.damage:
        warnings.warn(f'{file}: incomplete bag (no summary: the writer was killed); read up '
                      'to its last complete chunk (`halfcar recover` rewrites it)', BagWarning,
                      stacklevel=3)
    total = align.emitted + align.dropped
    if align.dropped:
        warnings.warn(f'{file}: dropped {align.dropped} of {total} stamps that lack one of the '
                      f'{len(TOPICS)} topics', BagWarning, stacklevel=3)
    if align.duplicates:
        warnings.warn(f'{file}: {align.duplicates} messages repeat a stamp of their topic; '
                      'kept the last of each', BagWarning, stacklevel=3)


def read_bag(path, namespace: str | None = None) -> RunData:
    """The whole bag as one `RunData` (the concatenation of `iter_blocks`)."""
    blocks = list(iter_blocks(path, namespace))
    if not blocks:
        z = np.zeros(0)
        cols = {rel: np.zeros((0, n_values(rel))) for rel in TOPICS}
        return run_data(z.astype(np.int64), cols)
    if len(blocks) == 1:
        return blocks[0]
    return RunData(**{name: np.concatenate([getattr(b, name) for b in blocks])
                      for name in RunData.__dataclass_fields__})


def read_metadata(path) -> dict[str, str]:
    """The ``custom_data`` of a bag ({} when there is none).

    From metadata.yaml; without one (a killed run), from the MCAP file's
    ``rosbag2`` metadata record or the ``halfcar`` record written at its start.
    """
    files, info = bag_files(path)
    if info is not None:
        return dict(info.get('custom_data') or {})
    for file in files:
        scan = McapScan(file)
        for _ in scan.chunks(decode=False):
            pass
        if 'rosbag2' in scan.metadata:
            try:
                inner = yaml.safe_load(scan.metadata['rosbag2'].get('serialized_metadata', ''))
                custom = inner.get('custom_data') if isinstance(inner, dict) else None
                if isinstance(custom, dict):
                    return {str(k): str(v) for k, v in custom.items()}
            except yaml.YAMLError:
                pass
        if 'halfcar' in scan.metadata:
            return dict(scan.metadata['halfcar'])
    return {}


def iter_messages(path, topics=None) -> Iterator[tuple[str, int, object]]:
    """Every message of a bag, chunk by chunk, deserialised: ``(topic, stamp [ns], msg)``."""
    ts = typestore()
    keep = None if topics is None else set(topics)
    files, _ = bag_files(path)
    for file in files:
        scan = McapScan(file)
        for chunk in scan.chunks():
            for cid, rec in chunk.messages.items():
                ch = scan.channels.get(cid)
                if ch is None or (keep is not None and ch['topic'] not in keep):
                    continue
                msgtype = scan.schemas.get(ch['schema_id'], ('',))[0]
                for r, n in zip(rec.tolist(), (chunk.lengths[cid] - 22).tolist()):
                    log = int(chunk.data[r + 15:r + 23].view('<u8')[0])
                    msg = ts.deserialize_cdr(chunk.data[r + 31:r + 31 + n].tobytes(), msgtype)
                    h = getattr(msg, 'header', None)
                    yield ch['topic'], (log if h is None else
                                        h.stamp.sec * 10**9 + h.stamp.nanosec), msg
