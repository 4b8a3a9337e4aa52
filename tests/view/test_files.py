"""Only files inside the folder can be resolved."""

from __future__ import annotations

import os

import pytest

from stylevla.view.files import OutsideError, resolve_under


@pytest.fixture
def tree(tmp_path):
    root = tmp_path / "folder"
    (root / "renders").mkdir(parents=True)
    (root / "renders" / "a.png").write_bytes(b"png")
    (tmp_path / "secret.txt").write_text("outside")
    (tmp_path / "folder-other").mkdir()
    (tmp_path / "folder-other" / "b.png").write_bytes(b"png")
    os.symlink(tmp_path / "secret.txt", root / "renders" / "link.png")
    return root


def test_inside(tree):
    assert resolve_under(tree, "renders/a.png") == (tree / "renders" / "a.png").resolve()
    assert resolve_under(tree, "renders/../renders/./a.png").name == "a.png"


@pytest.mark.parametrize(
    "rel",
    [
        "../secret.txt",
        "renders/../../secret.txt",
        "../folder-other/b.png",  # a sibling whose name starts like the folder's
        "renders/link.png",  # a link that points out
        "/etc/passwd",
        "//secret.txt",
        "renders",  # a folder
        "renders/missing.png",
        "renders/a.png\x00.txt",
        "",
    ],
)
def test_outside_or_not_a_file(tree, rel):
    with pytest.raises(OutsideError):
        resolve_under(tree, rel)
