"""Imported by the local executor's forkserver only (its preload list): runs bench.warm's
warm-up once there, unless the environment variable bench.warm.WARM_ENV is set. Every trial
process is forked from the warmed server (bench.warm says what that saves and why it changes
no result)."""

from __future__ import annotations

import os

from bench.warm import WARM_ENV, warm

WARMED = 0 if os.environ.get(WARM_ENV) else warm()
"""Warm-up trials that ran to completion in this process."""
