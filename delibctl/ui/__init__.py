"""``delibctl ui``: a read-only web view of a store (studies, batches, runs as they progress,
the report's figures and tables, comparisons, profile sets), served on 127.0.0.1 by default.

Starlette, uvicorn and Jinja2 are the optional extra ``delibctl[ui]``; this package is imported
only by the command (docs/ui.md).
"""
