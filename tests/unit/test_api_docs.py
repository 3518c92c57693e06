"""The examples of docs/api.md run as doctests: the public API does what its page says."""

from __future__ import annotations

import doctest
from pathlib import Path

import isjc_cosim

API_PAGE = Path(__file__).resolve().parents[2] / "docs" / "api.md"


def test_api_page_examples_run():
    res = doctest.testfile(str(API_PAGE), module_relative=False, verbose=False,
                           optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 10
    assert res.failed == 0, f"{res.failed} of {res.attempted} examples of docs/api.md failed"


def test_every_exported_name_resolves_and_is_documented():
    page = API_PAGE.read_text(encoding="utf-8")
    for name in isjc_cosim.__all__:
        assert getattr(isjc_cosim, name) is not None
        assert f"`{name}" in page, f"{name} is exported but docs/api.md does not name it"
