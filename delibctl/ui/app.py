"""The web application: GET routes only, over a store opened read-only.

Names travel in query strings (``/study?name=...``), never in paths: a stored name may hold
any character (``/``, ``..``, ``<script>``), and a query value is never taken for a file.
Templates are Jinja2 with autoescaping on; the static files are the package's own, looked up
by exact name in a table read once, so no request path ever reaches the file system.
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from typing import TYPE_CHECKING, Any

from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, Response
from starlette.routing import Route

from delibctl.ui import figures as uf
from delibctl.ui import views
from delibctl.ui.security import Guard

if TYPE_CHECKING:
    from jinja2 import Environment

    from delibctl.store.interface import ExperienceStore

STATIC_TYPES = {".css": "text/css; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".svg": "image/svg+xml"}
POLL_MS = 2000  # how often a page asks for progress


def _templates(poll_ms: int) -> Environment:
    from jinja2 import Environment, PackageLoader, StrictUndefined

    env = Environment(loader=PackageLoader("delibctl.ui", "templates"), autoescape=True, undefined=StrictUndefined)
    env.globals["poll_ms"] = poll_ms
    return env


def _static() -> dict[str, tuple[bytes, str]]:
    """Every file of the package's static folder by name, read once."""
    folder = resources.files("delibctl.ui") / "static"
    return {f.name: (f.read_bytes(), STATIC_TYPES[f.name[f.name.rfind("."):]])
            for f in folder.iterdir() if f.is_file() and f.name[f.name.rfind("."):] in STATIC_TYPES}


def _arg(request: Request, name: str) -> str:
    value = request.query_params.get(name)
    if not value:
        raise HTTPException(404, f"no {name} given")
    return value


class Pages:
    """The route handlers of one store."""

    def __init__(self, store: ExperienceStore, title: str, poll_ms: int) -> None:
        self.store, self.title = store, title
        self.env = _templates(poll_ms)
        self.files = _static()

    def page(self, template: str, status: int = 200, **values: Any) -> HTMLResponse:
        html = self.env.get_template(template).render(store_title=self.title, **values)
        return HTMLResponse(html, status_code=status)

    def index(self, request: Request) -> Response:
        from delibctl.experiments.subjects import listing

        # As `studies list --tag T [--all]`: ?tag=T (repeatable) keeps the rows carrying it, ?all=1
        # shows the archived ones too.
        tags = [t for t in request.query_params.getlist("tag") if t]
        show_all = request.query_params.get("all") == "1"
        rows = views.overview(self.store, tags, show_all)
        archived = 0 if show_all else sum(1 for i in self.store.list_studies(top=True) if i.archived_at is not None)
        return self.page("index.html", rows=rows, subjects=[s.name for s in listing(self.store)], tags=tags,
                         show_all=show_all, archived=archived)

    def study(self, request: Request) -> Response:
        from delibctl.experiments.subjects import listing

        name = _arg(request, "name")
        info = self.store.find_study(name)
        if info is None:
            raise HTTPException(404, f"no study or batch named {name!r} in this store")
        parts = [views.row_of(self.store, c) for c in self.store.list_studies(parent=name)]
        runs = [views.run_dict(r, self.store.stale_after_s) for r in self.store.list_runs(study=name, parts=True)]
        report = self._report(name)
        others = [s.name for s in listing(self.store) if s.name != name]
        return self.page("study.html", row=views.row_of(self.store, info), parts=parts, runs=runs, report=report,
                         others=others, loaded=views.now_text())

    def _report(self, name: str) -> views.Report:
        from delibctl.kinds.base import kind_of

        try:
            summary = uf.summary_of(self.store, name)
        except ValueError as exc:  # a part: reported with what it belongs to
            return views.Report([], [], str(exc))
        figures = uf.figures_of(summary)
        return views.Report(kind_of(summary["kind"]).tables(summary), [(n, c) for n, (c, _d) in figures.items()])

    def figure(self, request: Request) -> Response:
        name, figure = _arg(request, "study"), _arg(request, "name")
        try:
            summary = uf.summary_of(self.store, name)
        except ValueError as exc:
            raise HTTPException(404, str(exc)) from None
        found = uf.figures_of(summary).get(figure)
        if found is None:
            raise HTTPException(404, f"no figure {figure!r} of {name!r}")
        return Response(uf.png(lambda: found[1](summary, self.store)), media_type="image/png")

    def _pair(self, request: Request) -> tuple[list[str], dict[str, Any]]:
        names = [_arg(request, "a"), _arg(request, "b")]
        if names[0] == names[1]:
            raise HTTPException(404, "compare two different studies or batches")
        try:
            return names, uf.comparison_of(self.store, names)
        except ValueError as exc:
            raise HTTPException(404, str(exc)) from None

    def compare(self, request: Request) -> Response:
        from delibctl.experiments.subjects import listing
        from delibctl.kinds.base import Table
        from delibctl.report import subjects as rs

        if not (request.query_params.get("a") and request.query_params.get("b")):
            return self.page("choose.html", subjects=[s.name for s in listing(self.store)])
        names, comparison = self._pair(request)
        tables = [Table("side by side", rs.COMPARISON_COLUMNS, rs.comparison_rows(comparison)),
                  Table("tests (two-sided, 5%)", rs.TEST_COLUMNS, rs.tests_rows(comparison))]
        figures = [(n, c) for n, (c, _d) in uf.comparison_figures(comparison).items()]
        return self.page("compare.html", names=names, tables=tables, figures=figures)

    def compare_figure(self, request: Request) -> Response:
        _names, comparison = self._pair(request)
        found = uf.comparison_figures(comparison).get(_arg(request, "name"))
        if found is None:
            raise HTTPException(404, "no such comparison figure")
        return Response(uf.png(lambda: found[1](comparison, self.store)), media_type="image/png")

    def run(self, request: Request) -> Response:
        from delibctl.report.run_facts import run_facts, run_lines
        from delibctl.store.errors import StoreError

        try:
            info = self.store.get_run(_arg(request, "id"))
        except StoreError as exc:
            raise HTTPException(404, str(exc)) from None
        facts = run_facts(self.store, info)
        return self.page("run.html", run=views.run_dict(info, self.store.stale_after_s), lines=run_lines(facts)[1:-1])

    def profiles(self, request: Request) -> Response:
        return self.page("profiles.html", sets=self.store.profile_set_names())

    def profile(self, request: Request) -> Response:
        name = _arg(request, "name")
        if name not in {n for n, _e, _s in self.store.profile_set_names()}:
            raise HTTPException(404, f"no profile set named {name!r} in this store")
        provenance = self.store.profile_provenance(name)
        return self.page("profile.html", name=name, provenance=dataclasses.asdict(provenance)
                         if dataclasses.is_dataclass(provenance) else {})

    def profile_png(self, request: Request) -> Response:
        from delibctl.perception.layout import recorded_layout
        from delibctl.report.profiles import profile_heatmap

        name = _arg(request, "name")
        if name not in {n for n, _e, _s in self.store.profile_set_names()}:
            raise HTTPException(404, f"no profile set named {name!r} in this store")
        table = self.store.load_profiles(name)
        layout = recorded_layout(self.store.profile_provenance(name).layout)
        return Response(uf.png(lambda: profile_heatmap(table, layout, f"profile set {name}")), media_type="image/png")

    def progress(self, request: Request) -> Response:
        try:
            return JSONResponse(views.finite(views.progress(self.store, request.query_params.get("study"))))
        except LookupError as exc:
            return JSONResponse({"error": str(exc)}, status_code=404)

    def static(self, request: Request) -> Response:
        found = self.files.get(request.path_params["name"])
        if found is None:
            raise HTTPException(404, "no such file")
        return Response(found[0], media_type=found[1])

    def error(self, request: Request, exc: Exception) -> Response:
        status = exc.status_code if isinstance(exc, HTTPException) else 500
        detail = exc.detail if isinstance(exc, HTTPException) else "internal error"
        if request.url.path.startswith("/api/"):
            return JSONResponse({"error": detail}, status_code=status)
        return self.page("error.html", status=status, code=status, detail=detail)


def build_app(store: ExperienceStore, *, token: str | None = None, cookie: str = "delibctl_ui",
              hosts: tuple[str, ...] | None = None, title: str = "", poll_ms: int = POLL_MS) -> Any:
    """The ASGI application over ``store`` (opened read-only by the caller), behind its Guard."""
    p = Pages(store, title, poll_ms)
    get = ["GET"]
    routes = [
        Route("/", p.index, methods=get), Route("/study", p.study, methods=get), Route("/run", p.run, methods=get),
        Route("/figure.png", p.figure, methods=get), Route("/compare", p.compare, methods=get),
        Route("/compare.png", p.compare_figure, methods=get), Route("/profiles", p.profiles, methods=get),
        Route("/profile", p.profile, methods=get), Route("/profile.png", p.profile_png, methods=get),
        Route("/api/progress", p.progress, methods=get), Route("/static/{name}", p.static, methods=get),
    ]
    app = Starlette(routes=routes, exception_handlers={HTTPException: p.error, Exception: p.error})
    return Guard(app, token=token, cookie=cookie, hosts=hosts)
