"""``halfcar recover``: rewrite the good chunks of a killed or damaged bag as a whole bag.

The ``mcap recover`` / ``ros2 bag reindex`` of this project. Every message
of every chunk that decompresses and passes its CRC is copied, record for
record (same channel, times, sequence and payload), through the same
`mcap.writer.Writer` path as a recording, into a new bag directory with a
summary and a regenerated metadata.yaml; every other topic of the bag is
kept too. The run's ``custom_data`` comes from the old metadata.yaml when it
is readable, else from the MCAP metadata records (``rosbag2`` at the end of
a closed file, ``halfcar`` at the start of every file of ours).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from halfcar_bags.target import BagTarget, BagWriteError, partial_dirs
from halfcar_bags.bagfile import BagFile
from halfcar_bags.messages import BagError
from halfcar_bags.reader import bag_files
from halfcar_bags.scan import McapScan

__all__ = ['recover', 'Recovery', 'resolve_source']


@dataclass
class Recovery:
    """What `recover` did."""

    source: Path
    out: Path
    messages: int = 0
    chunks: int = 0
    dropped_unknown_channel: int = 0
    damage: list[tuple[Path, int, str]] = field(default_factory=list)

    def summary(self) -> str:
        """One line for the command line."""
        lost = f'; {len(self.damage)} damaged places skipped, first: {self.damage[0][0]} byte ' \
               f'{self.damage[0][1]}: {self.damage[0][2]}' if self.damage else ''
        unknown = (f'; dropped {self.dropped_unknown_channel} messages of unknown channels'
                   if self.dropped_unknown_channel else '')
        return (f'recovered {self.messages} messages in {self.chunks} chunks from '
                f'{self.source} into {self.out}{lost}{unknown}')


def resolve_source(path) -> tuple[Path, Path | None]:
    """The directory or file to read, and the target it was meant for (a killed run's).

    `path` may be a bag directory, an ``.mcap`` file, a killed run's
    ``.NAME.partial-PID`` directory, or the target ``NAME`` of a killed run
    (its newest partial directory is then used when ``NAME`` is not there).
    """
    path = Path(path)
    if path.name.startswith('.') and '.partial-' in path.name and path.is_dir():
        return path, path.parent / path.name[1:path.name.rindex('.partial-')]
    if path.exists():
        return path, None
    partial = partial_dirs(path)
    if partial:
        return partial[0], path
    raise BagError(f'{path}: no such bag (and no partial bag of a killed run beside it)')


def _refuse_source(src: Path, out: Path) -> None:
    """Refuse an `out` that is the source, holds it or lies inside it: recover never deletes
    (or writes into) what it reads."""
    here, there = src.resolve(), out.resolve()
    if there == here:
        raise BagError(f'{out}: the recovered bag cannot replace its own source; pass --out')
    if there in here.parents:
        raise BagError(f'--out {out}: holds the source {src}: the recovered bag cannot '
                       'replace it; choose another --out')
    if here in there.parents:
        raise BagError(f'--out {out}: is inside the source {src}: choose an --out outside it')


def _source_files(src: Path) -> tuple[list[Path], dict | None, str | None]:
    try:
        files, info = bag_files(src)
        return files, info, None
    except BagError as err:  # a damaged metadata.yaml: the MCAP files are what counts
        files = [src] if src.is_file() else sorted(src.glob('*.mcap'))
        if not files:
            raise
        return files, None, str(err)


def _custom_data(info: dict | None, scans: list[McapScan]) -> dict[str, str] | None:
    if info is not None and info.get('custom_data'):
        return dict(info['custom_data'])
    for scan in scans:
        if 'rosbag2' in scan.metadata:
            try:
                inner = yaml.safe_load(scan.metadata['rosbag2'].get('serialized_metadata', ''))
            except yaml.YAMLError:
                inner = None
            if isinstance(inner, dict) and isinstance(inner.get('custom_data'), dict):
                return {str(k): str(v) for k, v in inner['custom_data'].items()}
        if 'halfcar' in scan.metadata:
            return dict(scan.metadata['halfcar'])
    return None


def recover(path, out=None, force: bool = False) -> Recovery:
    """Rewrite the good chunks of bag `path` into bag `out`.

    Parameters
    ----------
    path : str or Path
        See `resolve_source`.
    out : str or Path, optional
        New bag directory. Default: the killed run's own target when it is
        free, else ``NAME_recovered`` beside the source.
    force : bool
        Replace an existing bag at `out`.

    Returns
    -------
    Recovery
    """
    src, meant = resolve_source(path)
    if out is None:
        if meant is not None and not meant.exists():
            out = meant
        else:
            base = meant if meant is not None else (src.parent / src.stem if src.is_file()
                                                    else src)
            out = base.parent / f'{base.name}_recovered'
    out = Path(out)
    _refuse_source(src, out)
    files, info, meta_problem = _source_files(src)
    report = Recovery(src, out)
    if meta_problem:
        report.damage.append((src / 'metadata.yaml', 0, meta_problem))
    target = BagTarget(out, force)
    tmp = target.acquire()
    try:
        bag = BagFile(tmp, out.name)
        scans = []
        ids: dict[tuple[Path, int], int] = {}
        for file in files:
            scan = McapScan(file)
            scans.append(scan)
            for chunk in scan.chunks():
                _copy_chunk(bag, scan, chunk, ids, report, file)
            report.damage += [(file, off, what) for off, what in scan.damage]
        custom = _custom_data(info, scans)
        if custom:
            bag.add_metadata('halfcar', custom)
        bag.close(custom)
    except OSError as exc:  # a full disk: one line naming the bag, the source untouched
        target.discard()
        raise BagWriteError(f'{out}: cannot write the bag: {exc.strerror or exc}') from None
    except BaseException:
        target.discard()
        raise
    target.commit()
    return report


def _copy_chunk(bag: BagFile, scan: McapScan, chunk, ids, report: Recovery, file: Path):
    data = chunk.data
    starts, new_ids, sizes = [], [], []
    for cid, rec in chunk.messages.items():
        key = (file, cid)
        if key not in ids:
            ch = scan.channels.get(cid)
            schema = scan.schemas.get(ch['schema_id']) if ch else None
            if ch is None or schema is None:
                report.dropped_unknown_channel += len(rec)
                continue
            name, encoding, msgdef = schema
            ids[key] = bag.add_topic(
                ch['topic'], name, msgdef=msgdef, schema_encoding=encoding,
                qos_text=ch['metadata'].get('offered_qos_profiles', ''),
                type_hash=ch['metadata'].get('topic_type_hash', ''),
                serialization_format=ch['encoding'])
        starts.append(rec)
        sizes.append(chunk.lengths[cid] + 9)
        new_ids.append(np.full(len(rec), ids[key], np.uint16))
    if not starts:
        return
    rec = np.concatenate(starts)
    cid = np.concatenate(new_ids)
    order = np.argsort(rec, kind='stable')
    rec, cid = rec[order], cid[order]
    lens = np.concatenate(sizes)[order]
    log = data[rec[:, None] + np.arange(15, 23)].copy().view('<u8')[:, 0]
    pieces, offsets, pos = [], np.empty(len(rec), np.uint64), 0
    for i, (s, n) in enumerate(zip(rec.tolist(), lens.tolist())):
        piece = bytearray(data[s:s + n].tobytes())
        piece[9:11] = struct.pack('<H', int(cid[i]))
        pieces.append(piece)
        offsets[i] = pos
        pos += n
    index = {int(c): (log[cid == c], offsets[cid == c]) for c in np.unique(cid)}
    bag.add_block(b''.join(pieces), index, int(log.min()), int(log.max()))
    report.messages += len(rec)
    report.chunks += 1
