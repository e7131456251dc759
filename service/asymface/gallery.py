"""The README's picture gallery: SVG faces of Table 1, biased faces, Figure 5's ambivalent pairs, and
Table 1's hand-set faces beside the model's (table1.html, table1.svg).

Writes files into one directory and nothing else; the faces themselves come from `core` (no HTTP here).
Run `python -m asymface.gallery [out_dir]` (default docs/gallery). The output is deterministic.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from .core.asymmetry import compose
from .core.lexicon import build_lexicon
from .core.parts import PARTS
from .core.render import GAIN, VIEWBOX_HEIGHT, VIEWBOX_WIDTH, face_geometry, render_face, render_svg
from .core.samples import PUBLISHED_BETA, TABLE1_SAMPLES, Sample

DEFAULT_OUT_DIR = "docs/gallery"


@dataclass(frozen=True, slots=True)
class Picture:
    """One gallery face: a file stem, a short label for the overview, a caption, and its recipe."""

    stem: str
    label: str
    caption: str
    left: str  # keyword of the character's own left side
    right: str
    bias: float = 0.0


def slug(text: str) -> str:
    """A sample's name as the gallery's file names and element ids spell it ("Very happy" -> "very-happy")."""
    return "-".join(text.lower().split())


#: One symmetric face per Table 1 emotion, through Eq. 1 with the published beta (not Table 1's own
#: hand-set intensities: the gallery shows what the service draws).
EMOTIONS: tuple[Picture, ...] = tuple(
    Picture(slug(s.name), s.name, f"{s.name}, both sides, b = 0", s.name.lower(), s.name.lower())
    for s in TABLE1_SAMPLES
)

#: Left-bias variants (Eq. 4) of the three basic emotions biased in the paper's user study (section 5.1).
BIASED: tuple[Picture, ...] = tuple(
    Picture(
        f"{word}-bias-{tag}",
        f"{word.capitalize()} b={b:+.1f}",
        f"{word.capitalize()}, b = {b:+.1f}: the {side} side more intense",
        word,
        word,
        b,
    )
    for word in ("sad", "peaceful", "afraid")
    for b, tag, side in ((0.5, "left", "character's left"), (-0.5, "right", "character's right"))
)

#: Figure 5's ambivalent feelings, with built-in words only (Table 1's 18 and "neutral"). The paper's
#: exact edits are in its Figure 5 boxes, which our copy lacks; we keep the keyword pairs and the one
#: edit its text states (smirk's b - 0.3), and replace words that are not built in:
#: - vicious (5c): "jealousy" (left) and "pleasure" (right) -> angry and pleasant, the nearest built-in
#:   feelings of the same valence.
#: - too good to be true (5e): "surprised" and "unfaithful" -> surprised (left) and disgusted (right):
#:   disgust is the built-in feeling closest to distrust (negative valence, some arousal, low
#:   dominance). Gloomy, the other candidate, reads as sadness rather than disbelief.
AMBIVALENT: tuple[Picture, ...] = (
    Picture("smirk", "Smirk", "Smirk (Fig. 5a): left neutral, right happy, b = -0.3", "neutral", "happy", -0.3),
    Picture("vicious", "Vicious", "Vicious (Fig. 5c): left angry, right pleasant", "angry", "pleasant"),
    Picture(
        "too-good-to-be-true",
        "Too good to be true",
        "Too good to be true (Fig. 5e): left surprised, right disgusted",
        "surprised",
        "disgusted",
    ),
    Picture(
        "pretend-to-be-cool",
        "Pretend to be cool",
        "Pretend to be cool (Fig. 5f): left anxious, right relaxed",
        "anxious",
        "relaxed",
    ),
)

_CELL_W, _CELL_H, _FACE_SCALE, _COLUMNS, _MARGIN, _HEADER = 112.0, 142.0, 0.5, 6, 12.0, 30.0


def fpa_pair(picture: Picture) -> tuple[list[float], list[float]]:
    """(left, right) 12-FPA lists of a picture, through `compose` with the published beta."""
    lexicon = build_lexicon()
    base = np.array([lexicon.lookup(picture.left).vad, lexicon.lookup(picture.right).vad], dtype=np.float64)
    _, fpa = compose(base, PUBLISHED_BETA, bias=picture.bias)
    return fpa[0].tolist(), fpa[1].tolist()


def overview_svg(pictures: Sequence[Picture]) -> str:
    """One SVG laying out `pictures` in a labelled grid, six to a row."""
    rows = -(-len(pictures) // _COLUMNS)
    width = 2 * _MARGIN + _COLUMNS * _CELL_W
    height = _HEADER + 2 * _MARGIN + rows * _CELL_H
    face_w = VIEWBOX_WIDTH * _FACE_SCALE
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width:g} {height:g}" width="{width:g}"'
        f' height="{height:g}" role="img" aria-labelledby="title">',
        '<title id="title">asymface gallery: the 18 emotions of Table 1, biased faces and ambivalent feelings</title>',
        '<rect width="100%" height="100%" fill="#ffffff"/>',
        f'<text x="{width / 2:g}" y="{_MARGIN + 16:g}" text-anchor="middle" font-family="sans-serif"'
        ' font-size="15" fill="#333333">asymface: left is the character\'s own left (viewer\'s right)</text>',
    ]
    for i, picture in enumerate(pictures):
        row, col = divmod(i, _COLUMNS)
        x = _MARGIN + col * _CELL_W
        y = _HEADER + _MARGIN + row * _CELL_H
        left, right = fpa_pair(picture)
        dx = x + (_CELL_W - face_w) / 2
        parts.append(f'<g transform="translate({dx:.2f} {y:.2f}) scale({_FACE_SCALE:g})">')
        parts.append(render_face(face_geometry(left, right), id_prefix=f"{picture.stem}-"))
        parts.append("</g>")
        parts.append(
            f'<text x="{x + _CELL_W / 2:.2f}" y="{y + VIEWBOX_HEIGHT * _FACE_SCALE + 14:.2f}"'
            f' text-anchor="middle" font-family="sans-serif" font-size="11" fill="#333333">'
            f"{escape(picture.label)}</text>"
        )
    parts.append("</svg>\n")
    return "".join(parts)


@dataclass(frozen=True, slots=True)
class Pair:
    """Two symmetric faces side by side under one title; each face is (tag, label, 12 FPAs)."""

    stem: str  # unique in its page; the faces' SVG ids start with "<stem>-<tag>-"
    title: str
    faces: tuple[tuple[str, str, tuple[float, ...]], tuple[str, str, tuple[float, ...]]]


#: The comparison's two faces of an emotion: Table 1's hand-set FPAs, then Eq. 1's prediction.
SOURCES = (
    ("table1", "Table 1", "the FPAs the paper's authors set by hand"),
    ("model", "model", "Eq. 1 with the published beta, through compose"),
)
_PAIR_COLUMNS, _PAIR_GAP, _PAIR_ROW_H, _PAIR_CELL_W = 3, 8.0, 160.0, 236.0


def sample_faces(sample: Sample) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(Table 1's 12 FPAs of `sample`, the model's 12 FPAs at its VAD); both sides get the same face."""
    _, fpa = compose(np.array([sample.vad, sample.vad], dtype=np.float64), PUBLISHED_BETA)
    return tuple(sample.fpa), tuple(fpa[0].tolist())


def sample_pairs(samples: Sequence[Sample] = TABLE1_SAMPLES) -> tuple[Pair, ...]:
    """One pair per sample: its Table 1 face, then the model's."""
    pairs = []
    for sample in samples:
        (t_tag, t_label, _), (m_tag, m_label, _) = SOURCES
        table1, model = sample_faces(sample)
        pairs.append(Pair(slug(sample.name), sample.name, ((t_tag, t_label, table1), (m_tag, m_label, model))))
    return tuple(pairs)


def pole_pairs() -> tuple[Pair, ...]:
    """One pair per FPA, every other FPA at 0: its negative pole (or rest, for the one-pole FPAs) and its
    positive pole, each at full intensity, titled with the action units of each pole."""
    pairs = []
    for i, part in enumerate(PARTS):
        low, high = [0.0] * len(PARTS), [0.0] * len(PARTS)
        low[i], high[i] = part.low, part.high
        high_label = f"+1 {'+'.join(part.positive.action_units)}"
        low_label = "0 rest" if part.negative is None else f"-1 {'+'.join(part.negative.action_units)}"
        pairs.append(
            Pair(
                f"fpa{part.id}",
                f"FPA{part.id} {part.name}",
                (("low", low_label, tuple(low)), ("high", high_label, tuple(high))),
            )
        )
    return tuple(pairs)


def _face_fragment(fpa: Sequence[float], id_prefix: str) -> str:
    return render_face(face_geometry(fpa, fpa), id_prefix=id_prefix)


def pairs_svg(pairs: Sequence[Pair], title: str) -> str:
    """One SVG laying out `pairs` three to a row, each title above its two faces and each face's label."""
    rows = -(-len(pairs) // _PAIR_COLUMNS)
    width = 2 * _MARGIN + _PAIR_COLUMNS * _PAIR_CELL_W
    height = _HEADER + 2 * _MARGIN + rows * _PAIR_ROW_H
    face_w, face_h = VIEWBOX_WIDTH * _FACE_SCALE, VIEWBOX_HEIGHT * _FACE_SCALE
    font = 'text-anchor="middle" font-family="sans-serif" fill="#333333"'
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width:g} {height:g}" width="{width:g}"'
        f' height="{height:g}" role="img" aria-labelledby="title">',
        f'<title id="title">{escape(title)}</title>',
        '<rect width="100%" height="100%" fill="#ffffff"/>',
        f'<text x="{width / 2:g}" y="{_MARGIN + 16:g}" {font} font-size="15">{escape(title)}</text>',
    ]
    for i, pair in enumerate(pairs):
        row, col = divmod(i, _PAIR_COLUMNS)
        x = _MARGIN + col * _PAIR_CELL_W
        y = _HEADER + _MARGIN + row * _PAIR_ROW_H
        parts.append(
            f'<text x="{x + _PAIR_CELL_W / 2:.2f}" y="{y + 13:.2f}" {font} font-size="13"'
            f' font-weight="bold">{escape(pair.title)}</text>'
        )
        left = x + (_PAIR_CELL_W - 2 * face_w - _PAIR_GAP) / 2
        for k, (tag, label, fpa) in enumerate(pair.faces):
            fx = left + k * (face_w + _PAIR_GAP)
            parts.append(f'<g transform="translate({fx:.2f} {y + 18:.2f}) scale({_FACE_SCALE:g})">')
            parts.append(_face_fragment(fpa, f"{pair.stem}-{tag}-"))
            parts.append("</g>")
            parts.append(
                f'<text x="{fx + face_w / 2:.2f}" y="{y + 18 + face_h + 12:.2f}" {font} font-size="10">'
                f"{escape(label)}</text>"
            )
    parts.append("</svg>\n")
    return "".join(parts)


_PAGE_CSS = """body{font-family:sans-serif;color:#333;margin:16px;max-width:1000px}
h1{font-size:20px}h2{font-size:17px}p{font-size:14px;line-height:1.4}
.pairs{display:grid;grid-template-columns:repeat(3,1fr);gap:10px 16px}
figure{margin:0;border:1px solid #ddd;border-radius:6px;padding:6px;text-align:center}
figcaption{font-weight:bold;font-size:15px}
.faces{display:flex;justify-content:center;gap:8px}
.face span{display:block;font-size:11px;color:#666}.vad{font-size:12px}
table{border-collapse:collapse;font-size:12px;margin-top:16px}
th,td{border:1px solid #ddd;padding:2px 5px;text-align:right}th{background:#f4f4f4}"""


def _fpa_heading(part_index: int) -> str:
    part = PARTS[part_index]
    poles = part.positive.name if part.negative is None else f"+ {part.positive.name} / - {part.negative.name}"
    return f'<th title="{escape(part.name)}: {escape(poles)}">FPA{part.id}</th>'


def _figures_html(pairs: Sequence[Pair], notes: Sequence[str]) -> str:
    cards = []
    for pair, note in zip(pairs, notes, strict=True):
        figures = []
        for tag, label, fpa in pair.faces:
            prefix = f"{pair.stem}-{tag}-"
            figures.append(
                f'<div class="face" id="{prefix}cell"><svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0'
                f' {VIEWBOX_WIDTH:g} {VIEWBOX_HEIGHT:g}" width="128" height="153.6" role="img"'
                f' aria-label="{escape(pair.title)}, {escape(label)}">{_face_fragment(fpa, prefix)}</svg>'
                f"<span>{escape(label)}</span></div>"
            )
        cards.append(
            f'<figure id="{pair.stem}"><figcaption>{escape(pair.title)}</figcaption>'
            f'<div class="faces">{"".join(figures)}</div><span class="vad">{escape(note)}</span></figure>'
        )
    return f'<div class="pairs">{"".join(cards)}</div>'


def comparison_html(samples: Sequence[Sample] = TABLE1_SAMPLES) -> str:
    """A self-contained HTML page (no script, no external file): each sample's Table 1 face beside the
    model's, both FPA vectors in one table, then each FPA's two poles."""
    pairs = sample_pairs(samples)
    rows = []
    for pair in pairs:
        for _, label, fpa in pair.faces:
            cells = "".join(f"<td>{value:+.2f}</td>" for value in fpa)
            rows.append(f"<tr><th>{escape(pair.title)}</th><th>{escape(label)}</th>{cells}</tr>")
    sources = "; ".join(f"<b>{label}</b>: {text}" for _, label, text in SOURCES)
    heading = "".join(_fpa_heading(i) for i in range(len(PARTS)))
    vad_notes = ["V {:+.2f}  A {:+.2f}  D {:+.2f}".format(*s.vad) for s in samples]
    poles = pole_pairs()
    pole_notes = [p.positive.name if p.negative is None else f"{p.negative.name} / {p.positive.name}" for p in PARTS]
    return "\n".join(
        (
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            "<title>asymface: Table 1's faces beside the model's</title>",
            f"<style>{_PAGE_CSS}</style></head><body>",
            "<h1>Table 1's 18 emotions: the paper's faces beside the model's</h1>",
            f"<p>Each pair draws one emotion twice, both sides alike. {sources}. Generated by"
            " <code>make gallery</code> (<code>python -m asymface.gallery</code>); do not edit by hand."
            " The renderer moves each FPA pole as FACS describes its action units, every displacement"
            f" multiplied by one gain of {GAIN:g} (core/render.py); the last section shows each pole alone.</p>",
            _figures_html(pairs, vad_notes),
            "<h2>The FPAs of each face</h2>",
            f"<table><tr><th>emotion</th><th>source</th>{heading}</tr>",
            *rows,
            "</table>",
            "<h2>Each FPA's poles, alone</h2>",
            _figures_html(poles, pole_notes),
            "</body></html>",
            "",
        )
    )


#: The comparison page's screenshots (taken in Chromium by `python -m tests.e2e.test_gallery docs/gallery`,
#: not by `main`, which needs no browser): file name, what it shows, and the page's figures it covers.
@dataclass(frozen=True, slots=True)
class Screenshot:
    name: str
    caption: str
    first: int  # index of the first <figure> of table1.html in the picture
    count: int


SCREENSHOTS: tuple[Screenshot, ...] = (
    Screenshot("table1-1.png", "the six basic emotions (Afraid to Surprised)", 0, 6),
    Screenshot("table1-2.png", "Anxious to Indifferent", 6, 6),
    Screenshot("table1-3.png", "Inspired to Shy", 12, 6),
)


def _index_md(sections: Sequence[tuple[str, Sequence[Picture]]]) -> str:
    lines = [
        "# Gallery",
        "",
        "Generated by `python -m asymface.gallery`; do not edit by hand. Every face comes from the service's",
        "pipeline (`compose` with the published beta of Table 1). Left is the character's own left, drawn",
        "on the viewer's right.",
        "",
        "![overview](overview.svg)",
        "",
        "## Table 1: the paper's faces beside the model's",
        "",
        "For each of Table 1's 18 emotions, the FPAs the paper's authors set by hand (left of each pair)",
        "and the model's prediction at the same VAD (right). The page [table1.html](table1.html) shows the",
        "same pairs with both FPA vectors in a table (the service serves it at `GET /gallery`);",
        "[poles.svg](poles.svg) shows each FPA's two poles alone.",
        "",
        "![Table 1 faces beside the model's](table1.svg)",
        "",
        "Screenshots of table1.html in headless Chromium (`python -m tests.e2e.test_gallery docs/gallery`):",
        "",
        *(f"- [{shot.name}]({shot.name}): {shot.caption}" for shot in SCREENSHOTS),
        "",
    ]
    for heading, pictures in sections:
        lines += [f"## {heading}", "", "| file | face |", "| --- | --- |"]
        lines += [f"| [{p.stem}.svg]({p.stem}.svg) | {p.caption} |" for p in pictures]
        lines.append("")
    return "\n".join(lines)


def main(out_dir: str | Path = DEFAULT_OUT_DIR) -> list[Path]:
    """Write every gallery SVG, overview.svg, table1.svg, poles.svg, table1.html and index.md into
    `out_dir`; return the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sections = (
        ("Table 1 emotions", EMOTIONS),
        ("Left bias (Eq. 4)", BIASED),
        ("Ambivalent feelings (Figure 5)", AMBIVALENT),
    )
    written: list[Path] = []
    for _, pictures in sections:
        for picture in pictures:
            left, right = fpa_pair(picture)
            path = out / f"{picture.stem}.svg"
            path.write_text(render_svg(left, right, title=picture.caption), encoding="utf-8")
            written.append(path)
    # The overview shows the emotions, then the ambivalent faces, then two biased ones: 24 cells, 4 rows.
    overview = (*EMOTIONS, *AMBIVALENT, *(p for p in BIASED if p.left == "sad"))
    pages = (
        ("overview.svg", overview_svg(overview)),
        ("table1.svg", pairs_svg(sample_pairs(), "Table 1: the paper's own faces (left of each pair) and the model's")),
        ("poles.svg", pairs_svg(pole_pairs(), "Each FPA's poles alone, every other FPA at 0")),
        ("table1.html", comparison_html()),
        ("index.md", _index_md(sections)),
    )
    for name, text in pages:
        path = out / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_OUT_DIR)
