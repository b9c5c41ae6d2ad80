"""``/docs``: the interactive OpenAPI page, served with Swagger UI vendored under
``gcs/api/static/swagger-ui`` (``swagger-ui-dist`` 5.x from npm, with its licence) instead of a
CDN, so it works on a machine with no internet (as field laptops often are).  Swagger UI 5
reads the OpenAPI 3.1 schema FastAPI writes.
"""

from __future__ import annotations

from fastapi import APIRouter, FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from gcs.api.routes.dashboard import STATIC_DIR

ASSETS_PATH = "/docs-assets"

router = APIRouter(include_in_schema=False)


@router.get("/docs", response_class=HTMLResponse)
async def swagger_ui() -> HTMLResponse:
    return get_swagger_ui_html(
        openapi_url="/openapi.json",
        title="Convoy-protection ground station: API",
        swagger_js_url=f"{ASSETS_PATH}/swagger-ui-bundle.js",
        swagger_css_url=f"{ASSETS_PATH}/swagger-ui.css",
        swagger_favicon_url="/static/favicon.svg",
    )


def install_docs(app: FastAPI) -> None:
    """Serve ``/docs`` and its assets from this machine (the app is built with docs_url=None)."""
    app.include_router(router)
    app.mount(ASSETS_PATH, StaticFiles(directory=STATIC_DIR / "swagger-ui"), name="docs-assets")
