"""The interactive API documentation, served from local files: Swagger UI at ``/v1/docs``.

The assets (Swagger UI's bundle and CSS) come from the ``fastapi-offline`` package and are served by the API itself at ``/v1/docs/assets``,
so the documentation works without the internet, like the rest of the product.
"""

from __future__ import annotations

from pathlib import Path

import fastapi_offline
from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from starlette.routing import Mount

ASSETS = Path(fastapi_offline.__file__).parent / "static"


def install(app: FastAPI, prefix: str) -> None:
    """Add the documentation pages and their assets under ``prefix``."""
    assets = f"{prefix}/docs/assets"
    openapi_url = app.openapi_url or f"{prefix}/openapi.json"

    async def swagger(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_swagger_ui_html(openapi_url=root + openapi_url, title=f"{app.title} - API",
                                   swagger_js_url=f"{root}{assets}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{root}{assets}/swagger-ui.css",
                                   swagger_favicon_url=f"{root}{assets}/favicon.png")

    app.add_api_route(f"{prefix}/docs", swagger, methods=["GET"], include_in_schema=False, tags=["docs"])
    app.router.routes.append(Mount(assets, app=StaticFiles(directory=ASSETS), name="docs-assets"))
