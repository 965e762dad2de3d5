"""Every code block of docs/api.md runs, in order, in one namespace (issue 12)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)


def test_the_api_page_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pandas", reason="docs/api.md uses DataFrames (the test extra installs pandas)")
    from delibctl.registry import FEATURES, PROCESSES, SELECTORS

    monkeypatch.chdir(tmp_path)
    blocks = _blocks()
    assert len(blocks) >= 4
    namespace: dict[str, object] = {}
    try:
        for k, block in enumerate(blocks):
            exec(compile(block, f"docs/api.md block {k + 1}", "exec"), namespace)  # noqa: S102
    finally:  # the page registers a process, a selector and a feature: leave the registry as it was
        PROCESSES.unregister("stopper")
        SELECTORS.unregister("cheapest")
        FEATURES.unregister("side")
    assert (tmp_path / "notebook.db").exists()


def test_frames_without_pandas_say_what_to_install(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import builtins

    from delibctl import api

    real = builtins.__import__

    def no_pandas(name, *args, **kwargs):  # type: ignore[no-untyped-def]
        if name == "pandas":
            raise ImportError("no pandas here")
        return real(name, *args, **kwargs)

    store = api.open_store(tmp_path / "e.db", create=True)
    monkeypatch.setattr(builtins, "__import__", no_pandas)
    assert api.studies(store) == []
    with pytest.raises(ImportError, match=r"pip install 'delibctl\[pandas\]'"):
        api.studies(store, as_frame=True)
    store.close()
