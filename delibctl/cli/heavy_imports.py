"""Heavy modules (pymunk, sqlalchemy, matplotlib, scipy) are imported inside the commands that
use them, so ``delibctl --help`` starts fast; a command that has imported them settles them here.
"""

from __future__ import annotations


def settle_imports(*modules: str) -> None:
    """Import a command's heavy modules now and exempt what they built from garbage collection.

    matplotlib, scipy and SQLAlchemy leave several hundred thousand long-lived objects; the
    first full collection afterwards (triggered by whatever allocates next, e.g. reading
    10,000 rows) would walk all of them, which cost ``report`` 0.1-0.2 s per run.
    ``gc.freeze`` moves them to the permanent generation; nothing of ours is among them.
    """
    import gc
    import importlib

    for name in modules:
        importlib.import_module(name)
    gc.freeze()
