"""The fault suite's switches (tests/faultlib.py, tests/test_faults.py, docs/fault-suite.md).

They are environment variables, so that a test can turn them on in a delibctl it starts as a
process of its own. This module is the one place that reads them: production code asks it
(``testhooks.hold_after()``) and holds no environment switch of its own. Each is read when
asked, not cached at import, so a test that sets one in its own process sees it. Unset, none
has any effect.

* ``DELIBCTL_REPORT_SAVED=1``: a batch says each committed trial on stderr as
  ``saved run=<id> trial=<index>``, the suite's evidence of what was committed.
* ``DELIBCTL_REPORT_RETRIED=1``: a store call that succeeded after a transient loss says so on
  stderr as ``retried <call> after <n> losses in <s> s`` (store/retry.py), the suite's evidence
  that a restart was met and survived, and how long it took.
* ``DELIBCTL_TEST_HOLD_AFTER=N``: a batch stops once it has committed N trials and waits there
  to be killed, so that a test's kill lands mid-batch however fast the machine is (waiting for
  "saved" lines alone races the batch's end). Each trial then commits on its own, so "after
  N" is exact.
* ``DELIBCTL_TEST_HOLD_UPGRADE=backup`` (or ``migrated``): ``db upgrade`` stops there (its
  backup written; every migration run, not yet committed) and waits to be signalled.
"""

from __future__ import annotations

import os
import sys
import time

REPORT_SAVED_ENV = "DELIBCTL_REPORT_SAVED"
REPORT_RETRIED_ENV = "DELIBCTL_REPORT_RETRIED"
HOLD_AFTER_ENV = "DELIBCTL_TEST_HOLD_AFTER"
HOLD_UPGRADE_ENV = "DELIBCTL_TEST_HOLD_UPGRADE"
# A held process nobody killed gives up after this long (a failed run), never lingers for good.
HOLD_SECONDS = 600.0


def report_saved() -> bool:
    """Whether a batch says each trial it commits ($DELIBCTL_REPORT_SAVED = 1)."""
    return os.environ.get(REPORT_SAVED_ENV) == "1"


def report_retried(call: str, losses: int, seconds: float) -> None:
    """Say a call survived ``losses`` transient losses in ``seconds``, if $DELIBCTL_REPORT_RETRIED = 1."""
    if os.environ.get(REPORT_RETRIED_ENV) == "1":
        print(f"retried {call} after {losses} losses in {seconds:.2f} s", file=sys.stderr, flush=True)


def hold_after() -> int | None:
    """The N of $DELIBCTL_TEST_HOLD_AFTER, or None when it is unset."""
    raw = os.environ.get(HOLD_AFTER_ENV, "").strip()
    if not raw:
        return None
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"{HOLD_AFTER_ENV}: expected a number of trials >= 1, got {raw!r}")
    return value


def hold_upgrade() -> str | None:
    """Where $DELIBCTL_TEST_HOLD_UPGRADE holds ``db upgrade`` ("backup", "migrated"), or None."""
    return os.environ.get(HOLD_UPGRADE_ENV)


def hold(said: str, seconds: float = HOLD_SECONDS) -> None:
    """Say ``said`` on stderr, then wait up to ``seconds`` to be killed or signalled; returning
    means nobody did, which the caller reports as its failure."""
    print(said, file=sys.stderr, flush=True)
    until = time.monotonic() + seconds
    while time.monotonic() < until:
        # In short sleeps: a signal that lands just before one starts is acted on at the next
        # (CPython runs handlers between bytecodes), not after the whole hold.
        time.sleep(0.1)
