"""JSON text for outputs: numpy scalars and arrays become plain numbers and lists.

Used by every writer of ``summary.json``, ``provenance.json`` and friends, and by the
CLI's ``--json`` output, so that all of them encode the same way.
"""

from __future__ import annotations

import json
import sys


def _default(o):
    # numpy is looked up, not imported: a numpy value can only come from a process that
    # has imported it, and `pointcal --help` (which prints through here) need not
    np = sys.modules.get("numpy")
    if np is None:
        return str(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    return str(o)


def dumps_json(obj) -> str:
    """JSON text of ``obj`` (indented); numpy values become plain JSON values.

    Examples
    --------
    >>> import numpy as np
    >>> dumps_json({"n": np.int64(3)})
    '{\\n  "n": 3\\n}'
    """
    return json.dumps(obj, indent=2, default=_default)
