"""``python -m jaxnav.sweep CONFIG.toml [--out DIR] [--resume] [--backend local|ray] [--quiet]``

The same as ``jaxnav sweep`` (one command-line implementation, :mod:`jaxnav.cli`): exit 0 on
success, 2 on bad input (one line on stderr), 1 on an internal error (``JAXNAV_DEBUG=1`` shows
the traceback).
"""

from __future__ import annotations

import sys


def main(argv=None) -> int:
    from jaxnav.cli import main as cli_main
    return cli_main(["sweep", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
