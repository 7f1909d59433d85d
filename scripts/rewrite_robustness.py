"""Write robustness tables (``OUT/robustness.md``) again from their rows (``OUT/robustness.json``) in this
version's format, evaluating nothing: ``.venv/bin/python scripts/rewrite_robustness.py OUT [OUT ...]``."""

from __future__ import annotations

import sys

from acemsl.robustness import rewrite_robustness

if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for out in sys.argv[1:]:
        print(rewrite_robustness(out))
