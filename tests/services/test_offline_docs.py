"""/docs and /redoc load everything from the coordinator itself: nothing from a CDN."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient
from svc_helpers import make_settings

from services.api.app import create_app

pytestmark = pytest.mark.services


@pytest.fixture
def client(redis_url, tmp_path):
    settings = make_settings(f"sqlite:///{tmp_path / 'p.db'}", redis_url, tmp_path)
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_api_docs_need_no_other_host(client, page):
    r = client.get(page)
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    refs = re.findall(r"""(?:src|href|url)\s*[=:]\s*['"]([^'"]+)['"]""", r.text)
    assert refs, r.text
    assert not [u for u in refs if re.match(r"^(https?:)?//", u)], refs  # all same-origin
    for ref in refs:
        got = client.get(ref)
        assert got.status_code == 200 and len(got.content) > 100, ref
    if page == "/docs":
        assert any(ref.endswith("swagger-ui-bundle.js") for ref in refs)
        assert "/openapi.json" in refs
