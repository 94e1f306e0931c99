"""Test-session settings: the oracle's on-disk plan cache (agents/controllers/plan_cache.py) in a folder of this
session, removed at its end, so tests neither read a user's cache nor leave plans in it (subprocesses inherit it)."""
from __future__ import annotations

import atexit
import os
import shutil
import tempfile

if "MAGLEV_PLAN_CACHE" not in os.environ:
    _folder = tempfile.mkdtemp(prefix="maglev-test-plans-")
    os.environ["MAGLEV_PLAN_CACHE"] = _folder
    atexit.register(shutil.rmtree, _folder, ignore_errors=True)
