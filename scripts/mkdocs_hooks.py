"""mkdocs hook: serve the repository's top-level Markdown files as pages of the docs site.

README.md becomes the home page and RESULTS.md, BENCHMARKS.md, benchmarks/results/*.md,
CHANGELOG.md and CONTRIBUTING.md become pages under ``project/``, so the site and GitHub show
the same files with no copies to keep in sync. Relative links are written for the files where
they are (README links ``docs/geometry.md``, docs/training.md links ``../RESULTS.md``); this
hook maps each link target from its repository path to its site path, and drops the reST role
prefix of docstring cross-references (``:class:`X` `` shows as ``X``). A target that is
neither a docs file nor one of these pages is left alone, so ``mkdocs build --strict`` still
reports it as broken.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[1]

#: repository path -> site source path of the repository pages served by the site
REPO_PAGES = {
    "README.md": "index.md",
    "RESULTS.md": "project/results.md",
    "BENCHMARKS.md": "project/benchmarks.md",
    "CHANGELOG.md": "project/changelog.md",
    "CONTRIBUTING.md": "project/contributing.md",
    **{
        f"benchmarks/results/{p.name}": f"project/benchmarks/{p.name}"
        for p in sorted((ROOT / "benchmarks" / "results").glob("*.md"))
    },
}
_SITE_TO_REPO = {site: repo for repo, site in REPO_PAGES.items()}
_LINK = re.compile(r"(\]\()([^)\s#]+)(#[^)\s]*)?(\))")
#: reST roles of the docstrings (``:class:`X` ``), which Markdown renders as ":class:<code>X</code>"
_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):(?=<code>)")


def _site_path(repo_path: str, docs_dir: str) -> str | None:
    """Site source path of a repository file, or ``None`` if the site does not serve it."""
    if repo_path in REPO_PAGES:
        return REPO_PAGES[repo_path]
    prefix = docs_dir.rstrip("/") + "/"
    return repo_path[len(prefix) :] if repo_path.startswith(prefix) else None


def on_files(files: Files, config: Any) -> Files:
    """Add the repository pages to the site's files."""
    for repo_path, site_path in REPO_PAGES.items():
        files.append(File.generated(config, site_path, abs_src_path=str(ROOT / repo_path)))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Rewrite relative links from repository paths to site paths."""
    docs_dir = posixpath.relpath(Path(config["docs_dir"]).as_posix(), ROOT.as_posix())
    site_src = page.file.src_uri
    repo_src = _SITE_TO_REPO.get(site_src, posixpath.join(docs_dir, site_src))

    def rewrite(match: re.Match[str]) -> str:
        target = match.group(2)
        if "://" in target or target.startswith(("/", "mailto:")):
            return match.group(0)
        repo_target = posixpath.normpath(posixpath.join(posixpath.dirname(repo_src), target))
        site_target = _site_path(repo_target, docs_dir)
        if site_target is None:
            return match.group(0)
        relative = posixpath.relpath(site_target, posixpath.dirname(site_src) or ".")
        return f"{match.group(1)}{relative}{match.group(3) or ''}{match.group(4)}"

    return _LINK.sub(rewrite, markdown)


def on_page_content(html: str, page: Any, config: Any, files: Files) -> str:
    """Drop the reST role prefixes of cross-references in docstrings, keeping the name."""
    return _ROLE.sub("", html)
