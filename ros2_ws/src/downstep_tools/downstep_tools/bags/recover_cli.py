"""scripts/recover_bag.py: rebuild a bag whose recorder died into a valid indexed MCAP."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from .recover import BagError, NothingToRecoverError, bag_problem, recover_bag, recovered_path

PROGRESS_MIN_BYTES = 32 * 1024 * 1024  # smaller bags are recovered without progress lines


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog='scripts/recover_bag.py',
        description='Rebuild an MCAP bag whose recorder died (SIGKILL, a crash, a full disk: no '
        'summary, index or footer) into a valid indexed MCAP. Every message of the complete '
        'chunks is copied with its schema, channel metadata, times and sequence number; the '
        'chunk the recorder was writing when it died is dropped (the recorder writes a chunk '
        'every 0.5 s of sim time, so at most that much is lost). <out>.counts.json is written '
        'beside the output, with the sequence gaps. Exit 0: recovered; 1: nothing to recover '
        '(no complete chunk); 2: not an MCAP bag (missing, empty, another format) or bad '
        'arguments.',
    )


def parse_args(argv):
    p = build_parser()
    p.add_argument('bag', type=Path, help='the bag to recover (.mcap)')
    p.add_argument(
        '--out',
        type=Path,
        default=None,
        help='the recovered bag (default: <stem>-recovered.mcap beside BAG)',
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = args.out if args.out is not None else recovered_path(args.bag)
    problem = bag_problem(args.bag)
    if problem is not None and ' is truncated' not in problem:
        print(f'recover_bag: error: {problem}', file=sys.stderr)
        return 2
    if problem is None:
        print(f'recover_bag: {args.bag} is complete (it has its summary); recovering it anyway')
    if out.exists():
        print(f'recover_bag: error: {out} exists; remove it or give --out', file=sys.stderr)
        return 2
    shown = {'tenth': 0}

    def progress(done: int, total: int) -> None:
        tenth = done * 10 // max(total, 1)
        if total >= PROGRESS_MIN_BYTES and tenth > shown['tenth']:
            shown['tenth'] = tenth
            mib = f'{done / 2**20:.0f} of {total / 2**20:.0f} MiB'
            print(
                f'recover_bag: {mib} read ({10 * tenth} %)',
                file=sys.stderr,
                flush=True,
            )

    try:
        recovery = recover_bag(args.bag, out, progress=progress)
    except BagError as exc:
        print(f'recover_bag: error: {exc}', file=sys.stderr)
        return 1 if isinstance(exc, NothingToRecoverError) else 2
    print(f'recover_bag: {recovery.describe()}')
    gaps = {t: n for t, n in recovery.summary.sequence_gaps.items() if n}
    if gaps:
        print(f'recover_bag: publisher sequence gaps (messages not in the bag): {gaps}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
