"""
Summarise an MCAP session file (``synchro_info``); salvage a killed recording.

Works on any rosbag2-compatible MCAP file. For synchro sessions it also lists every
shift: each message on a topic ending in ``shift_report``
(diagnostic_msgs/msg/DiagnosticStatus, one KeyValue per metric).
"""

import argparse
import json
from pathlib import Path
import sys
from typing import Dict, List, Optional, Sequence

from synchro_ros.console import Parser, pipe_safe
from synchro_ros.errors import SynchroError
from synchro_ros.io import health, session_reader, topic_qos

SHIFT_REPORT_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
HEALTH_TYPE = 'std_msgs/msg/String'


def shift_reports(summary: session_reader.SessionSummary) -> List[Dict[str, object]]:
    """
    Return every recorded shift report of a session, in log-time order.

    :param summary: the file's summary (gives the topics to read).
    :return: dicts with ``topic``, ``time_s`` (from the session start), ``level``,
        ``name``, ``message`` and ``values`` (key -> value strings).
    """
    topics = [t.topic for t in summary.topics
              if t.topic.endswith('shift_report') and t.type_name == SHIFT_REPORT_TYPE]
    if not topics:
        return []
    reports = []
    for msg in session_reader.iter_messages(summary.path, topics=topics):
        status = session_reader.decode_diagnostic_status(msg.data)
        reports.append({
            'topic': msg.topic,
            'time_s': (msg.log_time_ns - summary.start_ns) / 1e9,
            'level': topic_qos.LEVEL_NAMES.get(status.level, str(status.level)),
            'name': status.name,
            'message': status.message,
            'values': dict(status.values),
        })
    return reports


def health_ledgers(summary: session_reader.SessionSummary) -> Dict[str, Dict[str, object]]:
    """
    Return the last health ledger of each twin in a session (channels ``<node>/health``).

    :param summary: the file's summary.
    :return: channel -> the ledger (``io.health``), or ``{'error': ...}`` if unreadable.
    """
    topics = [t.topic for t in summary.topics
              if t.topic.endswith('/health') and t.type_name == HEALTH_TYPE]
    ledgers: Dict[str, Dict[str, object]] = {}
    if topics:
        for msg in session_reader.iter_messages(summary.path, topics=topics):
            try:
                ledgers[msg.topic] = health.decode_message(msg.data)
            except SynchroError as exc:
                ledgers[msg.topic] = {'error': str(exc)}
    return ledgers


def summary_dict(summary: session_reader.SessionSummary) -> Dict[str, object]:
    """
    Return the JSON form of a summary, with its shift reports.

    :param summary: the file's summary.
    :return: a JSON-serialisable dict.
    """
    return {
        'file': str(summary.path),
        'profile': summary.profile,
        'library': summary.library,
        'message_count': summary.message_count,
        'start_ns': summary.start_ns,
        'end_ns': summary.end_ns,
        'duration_s': summary.duration_s,
        'compression': summary.compression,
        'chunk_count': summary.chunk_count,
        'topics': [{'topic': t.topic, 'type': t.type_name, 'message_count': t.message_count,
                    'type_hash': t.type_hash} for t in summary.topics],
        'metadata': summary.metadata,
        'shifts': shift_reports(summary),
        'health': health_ledgers(summary),
    }


def format_text(info: Dict[str, object]) -> str:
    """
    Return the human-readable report of :func:`summary_dict` output.

    :param info: the dict.
    :return: text lines.
    """
    lines = [
        f'File:         {info["file"]}',
        f'Profile:      {info["profile"]} ({info["library"]})',
        f'Duration:     {info["duration_s"]:.3f} s',
        f'Messages:     {info["message_count"]}',
        f'Compression:  {info["compression"]} ({info["chunk_count"]} chunks)',
        'Topics:',
    ]
    topics = info['topics']
    width = max([len(t['topic']) for t in topics] + [5])
    type_width = max([len(t['type']) for t in topics] + [4])
    for t in topics:
        lines.append(f'  {t["topic"]:<{width}}  {t["type"]:<{type_width}}  '
                     f'{t["message_count"]:>8}')
    meta = info['metadata'].get('synchro_ros')
    if meta:
        lines.append(f'Session:      synchro_ros {meta.get("software_version", "?")}')
    shifts = info['shifts']
    if shifts:
        lines.append(f'Shifts:       {len(shifts)}')
    for index, shift in enumerate(shifts, 1):
        lines.append(f'  #{index} at {shift["time_s"]:.3f} s on {shift["topic"]}: '
                     f'{shift["level"]} {shift["message"]}'.rstrip())
        for key, value in shift['values'].items():
            lines.append(f'      {key}: {value}')
    for topic, doc in info.get('health', {}).items():
        lines.append(f'Health:       {topic} (at the end of the session)')
        for key, value in doc.items():
            if key not in ('format', 'version'):
                lines.append(f'  {key}: {value}')
    return '\n'.join(lines)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``synchro_info``."""
    parser = Parser(
        prog='synchro_info',
        description='Summarise an MCAP session: topics, types, counts, duration, '
                    'compression and, for synchro sessions, each shift with its report.')
    parser.add_argument('file', nargs='?', help='MCAP file')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--recover', metavar='OUT',
                        help='write a complete file OUT from what a killed recorder left')
    parser.add_argument('--foxglove-layout', metavar='NS', help='print the Foxglove layout '
                        'of a twin in namespace NS (/ for the root) instead; see --out')
    parser.add_argument('--out', metavar='FILE', help='write the layout to FILE instead')
    return parser


def _layout(namespace: str, out: Optional[str]) -> int:
    # Imported here: it needs the model's joint names, which plain summaries do not load.
    from synchro_ros.io import foxglove_layout
    try:
        text = foxglove_layout.write(namespace, out)
    except SynchroError as exc:
        print(f'synchro_info: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {out}' if out else text, end='\n' if out else '')
    return 0


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_info``; return the exit status (2: the file is damaged or unreadable)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.foxglove_layout is None and args.file is None:
        parser.error('the following arguments are required: file')
    if args.foxglove_layout is not None:
        return _layout(args.foxglove_layout, args.out)
    try:
        if args.recover:
            report = session_reader.recover(Path(args.file), Path(args.recover))
            print(f'recovered {report.message_count} messages in {report.chunks_kept} intact '
                  f'chunk(s) into {report.path}; lost {report.dropped_bytes} damaged bytes '
                  f'in {report.damaged_regions} region(s)')
            return 0
        path = Path(args.file)
        summary = session_reader.read_summary(path)
        session_reader.verify(path)
        info = summary_dict(summary)
    except SynchroError as exc:
        print(f'synchro_info: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(info, indent=2) if args.json else format_text(info))
    return 0


if __name__ == '__main__':
    sys.exit(main())
