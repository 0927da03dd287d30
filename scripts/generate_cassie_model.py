#!/usr/bin/env python3
"""Write (or check) the Cassie MJCF files from cassie_description.model_builder."""

from __future__ import annotations

import argparse
import difflib
from pathlib import Path
import sys

from cassie_description.model_builder import generated_files

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = ROOT / 'ros2_ws' / 'src' / 'cassie_description'
DEFAULT_OUT = PACKAGE_DIR / 'models'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=(
            'Write models/cassie.xml (robot), models/scene.xml (robot + floor) and '
            'models/cassie.urdf (the robot for viewers) of the '
            'cassie_description package from the parameter table cassie_parameters.py. '
            'With --check, write nothing and exit 1 if the files differ from what the builder '
            'makes.'
        )
    )
    parser.add_argument(
        '--check',
        action='store_true',
        help='compare the files with the builder output; exit 1 (and show a diff) if they differ',
    )
    parser.add_argument(
        '--out',
        type=Path,
        default=DEFAULT_OUT,
        help=f'directory of the model files (default: {DEFAULT_OUT.relative_to(ROOT)})',
    )
    args = parser.parse_args(argv)

    stale = []
    for name, text in generated_files().items():
        path = args.out / name
        if args.check:
            current = path.read_text() if path.is_file() else ''
            if current != text:
                stale.append(name)
                diff = difflib.unified_diff(
                    current.splitlines(True), text.splitlines(True), str(path), 'builder', n=1
                )
                sys.stdout.writelines(list(diff)[:60])
        else:
            args.out.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f'wrote {path}')
    if stale:
        print(
            f'{", ".join(stale)} differ from the builder output; '
            'run scripts/generate_cassie_model.py',
            file=sys.stderr,
        )
        return 1
    if args.check:
        print(f'{args.out}: up to date')
    return 0


if __name__ == '__main__':
    sys.exit(main())
