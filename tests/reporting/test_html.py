"""report.html: self-contained (inline CSS, PNGs as data URIs), one title, escaped text."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hftpc_bench.reporting import plots
from hftpc_bench.reporting.html import markdown_to_html, render_html

from .synthetic_run import META, synthetic_run_dir


@pytest.mark.slow
def test_render_html_is_self_contained(tmp_path: Path) -> None:
    d, df, _ = synthetic_run_dir(tmp_path)
    plots.plot_outputs(df, META, d / "figures" / "outputs.png")
    out = render_html(d)
    text = out.read_text(encoding="utf-8")
    assert out == d / "report.html"
    assert "data:image/png;base64," in text
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", text)
    assert "<script" not in text
    assert "<table>" in text and "<th>Comparison results</th>" in text
    assert "Chattering interval of position (rad)" in text
    assert "optimal: 101" in text  # status counts per controller
    assert "&#34;seed&#34;: 0" in text  # the manifest, pretty-printed (escaped)


def test_markdown_cells_are_escaped() -> None:
    html = markdown_to_html("| a | b |\n|---|---|\n| <script>x</script> | c \\| d |\n")
    assert "<script>" not in html and "&lt;script&gt;" in html
    assert "<td>c | d</td>" in html


def test_report_page_has_one_title_links_and_a_collapsed_manifest(tmp_path: Path) -> None:
    d, _, _ = synthetic_run_dir(tmp_path)
    text = render_html(d).read_text(encoding="utf-8")
    assert text.count("<h1>") == 1
    for f in ("steps.parquet", "summary.json", "table.md"):
        assert f'href="{f}"' in text
    assert re.search(r"<details><summary>manifest.json[^<]*</summary>\s*<pre>", text)


def test_the_page_leads_with_the_answer_and_ends_with_the_definitions(tmp_path: Path) -> None:
    d, _, _ = synthetic_run_dir(tmp_path)
    for name in ("inputs", "errors", "outputs"):  # the page orders them, not the file names
        (d / "figures" / f"{name}.png").write_bytes(b"\x89PNG\r\n\x1a\n" + name.encode())
    text = render_html(d).read_text(encoding="utf-8")
    at = {k: text.index(k) for k in ('id="findings"', 'id="fig-outputs"', 'id="fig-errors"',
                                      'id="table"', 'id="fig-inputs"', 'id="definitions"',
                                      'id="manifest"')}
    assert list(at) == sorted(at, key=at.get)  # in that order on the page
    assert "Per solved step" in text[at['id="findings"']:at['id="fig-outputs"']]
    assert "<figcaption>Tracked output of each controller" in text  # what it shows, not a name
    assert "**error**" not in text and "<strong>error</strong>" in text[at['id="definitions"']:]
    assert 'class="best"' in text and "carry no\ninformation" in text
