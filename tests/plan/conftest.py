"""tests/plan: puts this folder on sys.path for the shared synthetic-joint helpers (plan_helpers.py)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
