"""MkDocs hooks for the basil-gp site (``hooks:`` in mkdocs.yml; not a page).

- The notebooks in ``notebooks/`` become the pages ``notebooks/NAME.ipynb`` (rendered by
  mkdocs-jupyter, without running them), so they live in one place only.
- ``CHANGELOG.md`` becomes the page ``changelog.md``.
- A link from a page to a file of the repository outside ``docs/`` (``../bench/X.md``,
  which GitHub's view of ``docs/`` follows) points to its page on the site where it has
  one (a notebook), else to the file in the repository.
- The region between ``<!-- settings-reference -->`` and ``<!-- /settings-reference -->``
  of a page is written afresh from the run schema (``reference_markdown`` of
  ``basil_gp.base.settings``), so the site cannot drift from the flags, TOML keys and
  checks made of the same schema. ``python docs/hooks.py`` writes it into
  ``docs/reference.md`` too, for readers of the repository (a test checks it is current).
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"

_OUTSIDE_LINK = re.compile(r"\]\((?P<target>(?:\.\./)+[^)#\s]+)(?P<anchor>#[^)\s]*)?\)")


@event_priority(100)  # before mkdocs-jupyter turns .ipynb files into pages
def on_files(files, config):
    """Add every notebook as ``notebooks/NAME.ipynb`` and the changelog as a page."""
    for path in sorted(NOTEBOOKS.glob("*.ipynb")):
        # a File read from the repository root (mkdocs-jupyter's wrapper of a notebook
        # needs a real source directory, not a generated file)
        files.append(
            File(
                f"notebooks/{path.name}",
                src_dir=str(ROOT),
                dest_dir=config["site_dir"],
                use_directory_urls=config["use_directory_urls"],
            )
        )
    files.append(File.generated(config, "changelog.md", abs_src_path=str(ROOT / "CHANGELOG.md")))
    return files


SETTINGS_REFERENCE = re.compile(
    r"(<!-- settings-reference -->\n).*?(<!-- /settings-reference -->)", re.S
)
REFERENCE_PAGE = ROOT / "docs" / "reference.md"


def with_settings_reference(markdown: str) -> str:
    """``markdown`` with its settings-reference region written from the run schema."""
    from basil_gp.base.settings import reference_markdown

    return SETTINGS_REFERENCE.sub(
        lambda m: m.group(1) + reference_markdown().rstrip("\n") + "\n" + m.group(2), markdown
    )


def on_page_markdown(markdown: str, page, config, files) -> str:
    """The settings reference written in; links to files outside docs/ go to the
    repository."""
    markdown = with_settings_reference(markdown)
    repo = config.get("repo_url", "").rstrip("/")
    here = posixpath.dirname(page.file.src_uri)

    def outside(match: re.Match) -> str:
        target = posixpath.normpath(posixpath.join("docs", here, match.group("target")))
        anchor = match.group("anchor") or ""
        if target.startswith("docs/"):
            return match.group(0)
        if files.get_file_from_path(target) is not None:  # a page of the site (a notebook)
            return f"]({posixpath.relpath(target, here or '.')}{anchor})"
        if not repo:
            return match.group(0)
        return f"]({repo}/blob/main/{target}{anchor})"

    return _OUTSIDE_LINK.sub(outside, markdown)


if __name__ == "__main__":
    REFERENCE_PAGE.write_text(with_settings_reference(REFERENCE_PAGE.read_text()))
