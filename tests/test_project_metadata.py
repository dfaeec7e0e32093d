"""What the repository says about itself: its licence, how to cite it, and how it cites the paper."""
import subprocess
import tomllib
from pathlib import Path

import yaml

import delta_cosim

ROOT = Path(__file__).resolve().parents[1]
PAPER_TITLE = "A comparative study between PID and PD-SMC and PD-ASMC control applied on a delta robot"


def tracked_text_files():
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for name in names:
        path = ROOT / name
        if path.is_file() and path.suffix in {".md", ".py", ".yaml", ".mo", ".c", ".h", ".toml", ".cff", ""}:
            yield path


def test_the_license_is_the_mit_license_pyproject_declares():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    text = (ROOT / "LICENSE").read_text()
    assert pyproject["project"]["license"] == {"text": "MIT"}
    assert text.startswith("MIT License\n") and "Copyright (c) 2026 the delta-cosim authors" in text
    assert "Permission is hereby granted, free of charge" in text and 'THE SOFTWARE IS PROVIDED "AS IS"' in text


def test_citation_file_cites_this_version_and_references_the_paper():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    # the keys CFF 1.2.0 requires, of the software and of a reference
    assert cff["cff-version"] == "1.2.0" and {"authors", "message", "title"} <= cff.keys()
    assert cff["type"] == "software" and cff["title"] == "delta-cosim" and cff["license"] == "MIT"
    assert cff["version"] == delta_cosim.__version__ and cff["authors"] == [{"name": "the delta-cosim authors"}]
    [paper] = cff["references"]
    assert {"authors", "title", "type"} <= paper.keys() and paper["type"] == "article"
    assert paper["title"] == PAPER_TITLE and "delta-cosim reproduces" in paper["notes"]


def test_the_paper_is_cited_by_its_title_not_by_a_file_outside_the_repository():
    offenders = [str(p.relative_to(ROOT)) for p in tracked_text_files()
                 if p != Path(__file__) and "seed/paper" in p.read_text(encoding="utf-8", errors="replace")]
    assert offenders == []
    for doc in ("README.md", "docs/PHYSICS.md"):
        assert PAPER_TITLE in " ".join((ROOT / doc).read_text().split())
