"""``python -m jaxnav.sweep CONFIG.toml [--out DIR] [--resume] [--backend local|ray] [--quiet]``

The same as ``jaxnav sweep``. Exit 0 on success, 2 on bad input (one line on stderr), 1 on an
internal error (``JAXNAV_DEBUG=1`` shows the traceback).
"""

from __future__ import annotations

import argparse
import os
import sys

from jaxnav.errors import JaxnavError


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        raise SystemExit(2)


def build_parser(prog: str = "python -m jaxnav.sweep") -> argparse.ArgumentParser:
    p = _Parser(prog=prog, description="Run a parameter sweep defined in a TOML file.")
    p.add_argument("config", help="sweep TOML (see sweeps/*.toml)")
    p.add_argument("--out", default=None, help="results folder (default out/sweeps/<stem>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out, keeping finished chunks")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local devices, or Ray tasks (RAY_ADDRESS picks the cluster)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from jaxnav.sweep.runner import run_sweep
    try:
        res = run_sweep(args.config, args.out, resume=args.resume, backend=args.backend,
                        quiet=args.quiet)
    except JaxnavError as e:
        print(f"jaxnav sweep: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jaxnav sweep: interrupted (resume with --resume)", file=sys.stderr)
        return 130
    except Exception as e:
        if os.environ.get("JAXNAV_DEBUG"):
            raise
        print(f"jaxnav sweep: internal error: {type(e).__name__}: {e} "
              "(set JAXNAV_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1
    if not args.quiet:
        b = res.best
        print(f"jaxnav sweep: {res.episodes} episodes in {res.out_dir}; best point "
              f"{b['point_id']} objective {b['objective']:.4g} -> {res.out_dir}/best.json",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
