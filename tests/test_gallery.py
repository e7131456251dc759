"""Tests of gallery.py: what `make gallery` writes, that the comparison page draws Table 1's own FPAs beside
the model's, and that docs/gallery is what the code writes today."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from asymface import gallery
from asymface.core.asymmetry import compose
from asymface.core.parts import PARTS
from asymface.core.render import face_geometry, render_face
from asymface.core.samples import PUBLISHED_BETA, TABLE1_SAMPLES, Sample

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "gallery"
NS = {"svg": "http://www.w3.org/2000/svg"}


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    out = tmp_path_factory.mktemp("gallery")
    paths = gallery.main(out)
    assert all(p.parent == out for p in paths)
    return {p.name: p.read_text(encoding="utf-8") for p in paths}


def test_main_writes_the_comparison_page_its_svgs_and_the_index(written: dict[str, str]) -> None:
    for name in ("table1.html", "table1.svg", "poles.svg", "overview.svg", "index.md"):
        assert name in written
    for sample in TABLE1_SAMPLES:
        assert f"{gallery.slug(sample.name)}.svg" in written
    index = written["index.md"]
    assert "](table1.html)" in index and "![Table 1 faces beside the model's](table1.svg)" in index
    for shot in gallery.SCREENSHOTS:
        assert f"[{shot.name}]({shot.name})" in index


def test_main_is_deterministic(tmp_path: Path, written: dict[str, str]) -> None:
    again = {p.name: p.read_text(encoding="utf-8") for p in gallery.main(tmp_path)}
    assert again == written


@pytest.mark.parametrize("sample", TABLE1_SAMPLES, ids=[s.name for s in TABLE1_SAMPLES])
def test_each_pair_is_table1s_own_fpas_beside_the_models(sample: Sample, written: dict[str, str]) -> None:
    table1, model = gallery.sample_faces(sample)
    assert table1 == sample.fpa
    _, predicted = compose(np.array([sample.vad, sample.vad]), PUBLISHED_BETA)
    np.testing.assert_allclose(model, predicted[0], atol=0.0)
    slug = gallery.slug(sample.name)
    for tag, fpa in (("table1", table1), ("model", model)):
        # The same face fragment, ids and all, in the SVG grid and in the HTML page.
        fragment = render_face(face_geometry(fpa, fpa), id_prefix=f"{slug}-{tag}-")
        assert fragment in written["table1.svg"]
        assert fragment in written["table1.html"]
    # The two faces differ wherever Table 1 and the model differ (they do for every sample).
    assert table1 != model


def test_the_svg_grid_is_valid_svg_with_unique_ids(written: dict[str, str]) -> None:
    for name in ("table1.svg", "poles.svg"):
        root = ET.fromstring(written[name])
        ids = [el.attrib["id"] for el in root.iter() if "id" in el.attrib]
        assert len(ids) == len(set(ids)), name
    root = ET.fromstring(written["table1.svg"])
    names = {el.text for el in root.iter(f"{{{NS['svg']}}}text")}
    assert {s.name for s in TABLE1_SAMPLES} <= names


def test_html_page_is_self_contained_and_tabulates_both_vectors(written: dict[str, str]) -> None:
    page = written["table1.html"]
    for external in ("<script", "src=", "href=", "@import", "url(http"):
        assert external not in page
    assert page.count("<figure ") == len(TABLE1_SAMPLES) + len(PARTS)
    for sample in TABLE1_SAMPLES:
        cells = "".join(f"<td>{v:+.2f}</td>" for v in sample.fpa)
        assert f"<tr><th>{sample.name}</th><th>Table 1</th>{cells}</tr>" in page


def test_pole_pairs_put_one_fpa_at_each_end_of_its_range() -> None:
    pairs = gallery.pole_pairs()
    assert len(pairs) == len(PARTS)
    for i, (pair, part) in enumerate(zip(pairs, PARTS, strict=True)):
        (_, low_label, low), (_, high_label, high) = pair.faces
        assert low[i] == part.low and high[i] == part.high
        assert all(v == 0.0 for j, v in enumerate(low + high) if j % len(PARTS) != i)
        assert high_label.endswith("+".join(part.positive.action_units))
        if part.negative is not None:
            assert low_label.endswith("+".join(part.negative.action_units))


def test_committed_gallery_is_what_make_gallery_writes(written: dict[str, str]) -> None:
    stale = [name for name, text in written.items() if (DOCS / name).read_text(encoding="utf-8") != text]
    assert stale == [], f"docs/gallery is stale ({', '.join(stale)}): run `make gallery` and commit it"
    for shot in gallery.SCREENSHOTS:
        path = DOCS / shot.name
        assert path.is_file(), f"{path} is missing: run `python -m tests.e2e.test_gallery docs/gallery`"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
