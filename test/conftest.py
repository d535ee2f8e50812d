"""Shared test set-up: make test/ importable (the tests own their data generators)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
