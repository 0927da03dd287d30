#!/usr/bin/env python3
"""Generate OSQP's embedded (mode 2) workspaces of the dense TSC QP, one per number of stance feet.

Sets up the same dense problems `downstep_controller.qp_solver.DenseQPSolver` builds (n
variables; P's upper triangle and all of A as explicit entries; m = n + rows_per_foot * n_feet)
with `ControllerParams`' OSQP defaults, and writes into --out:

- `osqp_configure.h` (one for all workspaces; the generator checks that they agree),
- `<prefix>workspace.c/.h` per workspace (OSQP's `codegen(parameters='matrices')`),
- `<prefix>state.c` per workspace: compiles the workspace and lists every global it defines
  (address and size), so that the C++ side can save and restore a workspace's whole state,
- `osqp_workspaces.c`: the table of workspaces that `src/osqp_workspaces.h` declares.

The build (cmake/osqp_embedded.cmake) runs this; nothing it writes is committed.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
import re
import sys
import tempfile

_OSQP_KWARGS = {  # DenseQPSolver keyword <- ControllerParams field
    'max_iter': 'osqp_max_iter',
    'eps_abs': 'osqp_eps_abs',
    'eps_rel': 'osqp_eps_rel',
    'rho': 'osqp_rho',
    'polish': 'osqp_polish',
}
# A global defined in OSQP's generated workspace: `<type> <prefix>name[<size>] = {` or `... ;`
_GLOBAL = re.compile(
    r'^(?P<type>[A-Za-z_]\w*)\s+(?P<name>[A-Za-z_]\w*)(\[\d+\])?\s*(=\s*\{|;)\s*$'
)


def _load(path: Path, name: str):
    """Import one module from a file (the build runs before downstep_controller is installed)."""
    if not path.is_file():
        raise FileNotFoundError(f'{path} does not exist')
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def workspace_globals(source: str, prefix: str) -> list[str]:
    """Names of the globals OSQP's generated workspace defines, in file order.

    Raises ValueError on a top-level line that is neither a recognised definition nor a
    comment, preprocessor line or initialiser: a global missed here would not be saved and
    restored with the workspace's state.
    """
    names, depth = [], 0
    for lineno, line in enumerate(source.splitlines(), 1):
        stripped = line.strip()
        if depth == 0 and stripped and not stripped.startswith(('#', '/*', '*', '//')):
            m = _GLOBAL.match(stripped)
            if m is None or not m.group('name').startswith(prefix):
                raise ValueError(f'unrecognised top-level line {lineno} of a workspace: {line!r}')
            names.append(m.group('name'))
        depth += line.count('{') - line.count('}')
    if not names:
        raise ValueError('the generated workspace defines no globals')
    return names


def generate(out: Path, controller_pkg: Path, n: int, rows_per_foot: int, feet: list[int]) -> None:
    """Write the workspaces and their tables into `out` (see the module docstring)."""
    params = _load(controller_pkg / 'params.py', '_tsc_gen_params')
    qp_solver = _load(controller_pkg / 'qp_solver.py', '_tsc_gen_qp_solver')
    defaults = params.ControllerParams()
    kwargs = {k: getattr(defaults, f) for k, f in _OSQP_KWARGS.items()}
    if kwargs['polish']:
        raise ValueError('ControllerParams.osqp_polish is True, but embedded OSQP cannot polish')
    out.mkdir(parents=True, exist_ok=True)
    configure = None
    rows = []
    for k in feet:
        m = n + rows_per_foot * k
        prefix = f'tsc{k}_'
        # The very setup the wheel's path uses, before any solve: the generated workspace is
        # the state of a fresh DenseQPSolver.
        dense = qp_solver.DenseQPSolver(n, m, **kwargs)
        with tempfile.TemporaryDirectory() as tmp:
            dense._solver.codegen(
                tmp,
                parameters='matrices',
                prefix=prefix,
                extension_name=None,
                include_codegen_src=False,
                force_rewrite=True,
            )
            tmp = Path(tmp)
            # the configure header carries a time stamp in its comment; compare the defines
            conf = tmp.joinpath('osqp_configure.h').read_text()
            conf_defs = [ln for ln in conf.splitlines() if ln.startswith('#')]
            if configure is None:
                configure = conf
                configure_defs = conf_defs
            elif conf_defs != configure_defs:
                raise ValueError(f'workspace {prefix} needs another osqp_configure.h')
            ws_c = tmp.joinpath(f'{prefix}workspace.c').read_text()
            ws_h = tmp.joinpath(f'{prefix}workspace.h').read_text()
        names = workspace_globals(ws_c, prefix)
        _write(out / f'{prefix}workspace.c', ws_c)
        _write(out / f'{prefix}workspace.h', ws_h)
        regions = '\n'.join(f'  {{&{g}, sizeof({g})}},' for g in names)
        _write(
            out / f'{prefix}state.c',
            f'/* Generated by generate_osqp.py: workspace {prefix} and its globals. */\n'
            f'#include "{prefix}workspace.c"\n#include "osqp_workspaces.h"\n\n'
            f'const TscOsqpRegion {prefix}regions[] = {{\n{regions}\n}};\n'
            f'const int {prefix}n_regions = {len(names)};\n',
        )
        rows.append((k, m, prefix))
    _write(out / 'osqp_configure.h', configure)
    externs = '\n'.join(
        f'extern OSQPSolver {p}solver;\nextern const TscOsqpRegion {p}regions[];\n'
        f'extern const int {p}n_regions;'
        for _, _, p in rows
    )
    table = '\n'.join(
        f'  {{{k}, {n}, {m}, &{p}solver, {p}regions, &{p}n_regions}},' for k, m, p in rows
    )
    _write(
        out / 'osqp_workspaces.c',
        '/* Generated by generate_osqp.py: the embedded workspaces of the dense TSC QP. */\n'
        '#include "osqp_workspaces.h"\n\n'
        f'{externs}\n\nconst TscOsqpWorkspace tsc_osqp_workspaces[] = {{\n{table}\n}};\n'
        f'const int tsc_osqp_n_workspaces = {len(rows)};\n',
    )


def _write(path: Path, text: str) -> None:
    """Write only on change, so that a re-run does not force a recompile."""
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument('--out', required=True, type=Path, help='output folder (created)')
    ap.add_argument(
        '--controller-pkg',
        required=True,
        type=Path,
        help='the downstep_controller Python package folder (params.py, qp_solver.py)',
    )
    ap.add_argument('--n', type=int, default=10, help='QP variables (default: %(default)s)')
    ap.add_argument(
        '--rows-per-foot',
        type=int,
        default=9,
        help='constraint rows per stance foot, added to n (default: %(default)s)',
    )
    ap.add_argument(
        '--feet',
        type=int,
        nargs='+',
        default=[1, 2],
        help='numbers of stance feet, one workspace each (default: 1 2)',
    )
    args = ap.parse_args(argv)
    if args.n < 1 or args.rows_per_foot < 0 or any(k < 1 for k in args.feet):
        ap.error('--n and --feet must be >= 1, --rows-per-foot >= 0')
    if len(set(args.feet)) != len(args.feet):
        ap.error(f'--feet has duplicates: {args.feet}')
    try:
        generate(args.out, args.controller_pkg, args.n, args.rows_per_foot, args.feet)
    except FileNotFoundError as exc:  # a wrong --controller-pkg
        print(f'generate_osqp.py: {exc}', file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f'generate_osqp.py: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
