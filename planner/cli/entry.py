"""The ``pointcal`` console script: imports the CLI root, then runs it.

Importing the CLI root pulls in numpy, pandas, astropy and typer, which takes a second or
two; a Ctrl-C in that window would otherwise end in Python's own traceback, before the
CLI's error handling exists. This module (and the ``planner.cli`` package file above it)
imports nothing heavy, so it is the smallest thing the console script can import.
"""

from __future__ import annotations

import sys

EXIT_INTERRUPTED = 130  # the same code as catalog.errors.EXIT_INTERRUPTED, without importing it


def main() -> int:
    """Import and run :func:`planner.cli.root.main`; a Ctrl-C during the import exits 130.

    Examples
    --------
    >>> import sys; sys.argv = ["pointcal", "--help"]  # doctest: +SKIP
    >>> main()  # doctest: +SKIP
    """
    try:
        from planner.cli.root import main as cli_main
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted (Ctrl-C) while starting; nothing was written\n")
        return EXIT_INTERRUPTED
    return cli_main()


if __name__ == "__main__":  # pragma: no cover - python -m planner.cli.entry
    sys.exit(main())
