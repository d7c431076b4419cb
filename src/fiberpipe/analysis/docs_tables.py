"""Rewrite the generated parameter tables of docs/analysis.md from the analyses' declarations.

    python3 -m fiberpipe.analysis.docs_tables [docs/analysis.md ...]

(analysis/catalogue.py: ``markdown_tables``, ``rewrite``; the test that the file holds exactly the generated
tables is tests/test_analysis_classes.py.)
"""

import sys

from .catalogue import rewrite


def main(argv: list[str]) -> int:
    for name in argv or ["docs/analysis.md"]:
        print(f"{name}: {'rewritten' if rewrite(name) else 'unchanged'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
