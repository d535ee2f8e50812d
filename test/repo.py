"""Where the tests find the repository's own files."""
from pathlib import Path

#: The checkout: README.md, config/, data/, package.xml, setup.py ...
ROOT = Path(__file__).resolve().parents[1]
