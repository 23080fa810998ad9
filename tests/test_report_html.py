"""The full calibration report (graphcal.report.document, graphcal.report.plots, ``graphcal report``).

The HTML must be one self-contained file that a real browser renders: the
Chromium test fails (it does not skip) when Chromium is missing, because CI
installs it (.ci/run).
"""

from __future__ import annotations

import base64
import csv
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from graphcal import cli, figures
from graphcal.data.dataset import load_dataset, resolve_dataset
from graphcal.estimation.solve import solve
from graphcal.report import document, plots

BUNDLED = "irb140_table52"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SECTION_IDS = [sid for sid, _ in document.SECTIONS]
CHROMIUM_CANDIDATES = ("chromium", "chromium-browser", "/usr/bin/chromium")


# ----------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def solved():
    """(result, dataset, identifiability) of the bundled dataset."""
    dataset = load_dataset(BUNDLED)
    result = solve(dataset)
    return result, dataset, document.report_identifiability(result, dataset)


@pytest.fixture(scope="module")
def html_text(solved) -> str:
    return document.report_html(*solved)


def _run(argv: list[str]) -> int:
    """Run ``graphcal report ...`` as the command line does."""
    return cli.main(argv)


# --------------------------------------------------------------------- HTML
def test_html_has_every_section_and_no_external_reference(html_text):
    for sid in SECTION_IDS:
        assert f'<section id="{sid}">' in html_text, sid
    for heading in (h for _, h in document.SECTIONS):
        assert f"<h2>{heading}</h2>" in html_text
    lowered = html_text.lower()
    for external in ("http://", "https://", 'src="//', "src='//", "<link", "<script", "url(", "@import"):
        assert external not in lowered, external
    sources = re.findall(r'<img[^>]*\ssrc="([^"]*)"', html_text)
    assert len(sources) == 4
    for src in sources:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1]).startswith(PNG_MAGIC)
    assert re.findall(r'href="([^"]*)"', html_text) == [f"#{sid}" for sid in SECTION_IDS]


def test_html_shows_the_tables(html_text, solved):
    result, _, ident = solved
    assert "<th>a_i [um]</th>" in html_text  # Table 5.2 layout
    assert "-934.15 um" in html_text  # a1 deviation of the bundled dataset
    assert "(fixed)" in html_text and "mrad" in html_text
    assert "zero Jacobian column" in html_text  # alpha6's reason
    assert f"{ident.observability.o1:.4g}" in html_text
    assert ident.observability.verdict.split(" ")[0] in html_text


def test_html_escapes_text(solved):
    result, dataset, ident = solved
    evil = replace(result, dataset_name='<img src="https://x.example/a.png">&')
    text = document.report_html(evil, dataset, ident)
    assert '<img src="https://' not in text
    assert "&lt;img src=&quot;https://x.example/a.png&quot;&gt;&amp;" in text


def _chromium() -> str:
    for name in CHROMIUM_CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    message = ("Chromium is not installed (CI installs Debian's chromium in .ci/run; "
               "locally: apt-get install chromium)")
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        pytest.fail(message)  # CI must render the page in a real browser
    pytest.skip(message)


def test_html_renders_in_headless_chromium(html_text, tmp_path):
    import matplotlib.image as mpimg

    page = tmp_path / "report.html"
    page.write_text(html_text, encoding="utf-8")
    shot = tmp_path / "shot.png"
    with tempfile.TemporaryDirectory(prefix="graphcal-chromium-") as profile:
        proc = subprocess.run(
            [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--window-size=1200,3000", f"--screenshot={shot}",
             page.resolve().as_uri()],
            capture_output=True, text=True, timeout=120,
        )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert shot.is_file(), proc.stderr[-2000:]
    rgb = mpimg.imread(shot)[..., :3]
    assert rgb.shape[:2] == (3000, 1200)
    inked = float(np.mean(np.any(rgb < 0.94, axis=-1)))
    colours = len(np.unique((rgb * 255).round().astype(np.uint8).reshape(-1, 3), axis=0))
    saturated = float(np.mean(rgb.max(axis=-1) - rgb.min(axis=-1) > 0.3))  # the plots' reds and blues
    assert inked > 0.10, f"only {inked:.1%} of the page is not white"
    assert colours > 500, f"only {colours} distinct colours"
    assert saturated > 0.01, f"only {saturated:.2%} saturated pixels: the figures did not render"


# ----------------------------------------------------------------- Markdown
def test_markdown_has_the_same_sections_and_linked_pngs(solved, tmp_path):
    text = document.report_markdown(*solved, image_dir=tmp_path, image_prefix="r_")
    for sid, heading in document.SECTIONS:
        assert f'<a id="{sid}"></a>\n\n## {heading}\n' in text
        assert f"](#{sid})" in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]*)\)", text)
    assert links == ["r_correlation.png", "r_residual_histogram.png", "r_residual_index.png", "r_sphere.png"]
    for link in links:
        assert (tmp_path / link).read_bytes().startswith(PNG_MAGIC)
    assert "http://" not in text and "https://" not in text
    assert "| Link | a_i [um] | alpha_i [mrad] |" in text


def test_markdown_without_image_dir_embeds_the_images(solved):
    text = document.report_markdown(*solved)
    links = re.findall(r"!\[[^\]]*\]\(([^)]*)\)", text)
    assert len(links) == 4 and all(link.startswith("data:image/png;base64,") for link in links)


# -------------------------------------------------------------------- plots
def test_identified_sphere_deviation_is_the_residual(solved):
    result, dataset, _ = solved
    dev = plots.sphere_deviations(result, dataset)
    np.testing.assert_allclose(dev["identified"], result.residuals, rtol=0, atol=1e-12)
    assert np.sqrt(np.mean(dev["nominal"] ** 2)) > 10 * result.residual_rms  # the errors it identified


def test_every_axis_is_labelled_with_a_unit(solved):
    result, dataset, _ = solved
    figs = [plots.correlation_figure(result), plots.residual_histogram_figure(result),
               plots.residual_index_figure(result), plots.sphere_figure(result, dataset)]
    for fig in figs:
        for ax in fig.axes:
            labels = [ax.get_xlabel(), ax.get_ylabel()] + ([ax.get_zlabel()] if hasattr(ax, "get_zlabel") else [])
            labels = [lab for lab in labels if lab] or [ax.get_ylabel()]
            for label in labels:
                assert re.search(r"\((um|mm|count|dimensionless|name|0-based)[^)]*\)", label), label
    fig = figs[0]
    image = fig.axes[0].images[0]
    assert image.get_clim() == (-1.0, 1.0) and image.get_cmap().name == "RdBu_r"
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == list(result.names)
    assert figures.figure_png(fig).startswith(PNG_MAGIC)


def test_plots_leave_pyplot_alone():
    code = (
        "import sys\n"
        "from graphcal.data.dataset import load_dataset\nfrom graphcal.estimation.solve import solve\n"
        "from graphcal import figures\nfrom graphcal.report import plots\n"
        f"ds = load_dataset('{BUNDLED}'); r = solve(ds)\nfigures.figure_png(plots.residual_index_figure(r))\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


# ---------------------------------------------------------------------- CLI
def test_report_from_a_dataset_writes_html_markdown_and_pngs(tmp_path, capsys):
    html_path, md_path = tmp_path / "out.html", tmp_path / "out.md"
    assert _run(["report", BUNDLED, "--html", str(html_path), "--markdown", str(md_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("[[Calibration]]") and "[[Identifiability]]" in out
    assert html_path.read_text().startswith("<!DOCTYPE html>")
    assert '<a id="observability"></a>' in md_path.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "out.html", "out.md", "out_correlation.png", "out_residual_histogram.png", "out_residual_index.png",
        "out_sphere.png"]


@pytest.fixture()
def result_json(tmp_path: Path) -> Path:
    """A result JSON of the bundled dataset, as graphcal solve --json writes it."""
    return solve(load_dataset(BUNDLED)).write_json(tmp_path / "result.json")


def test_report_from_a_result_json_reads_it(result_json, tmp_path, capsys, html_text):
    out = tmp_path / "from_json.html"
    assert _run(["report", str(result_json), "--html", str(out)]) == 0
    assert "[[Calibration]]" in capsys.readouterr().out
    assert out.read_text() == html_text  # the result as written, the same report


def test_report_resolve_checks_the_result_reproduces(result_json, tmp_path, capsys, html_text):
    out = tmp_path / "resolved.html"
    assert _run(["report", str(result_json), "--resolve", "--html", str(out)]) == 0
    assert "[[Reproducibility]]" in capsys.readouterr().out
    assert out.read_text() == html_text


def _one_line_error(capsys, path: Path, stdout: str | None = None) -> str:
    """The single stderr line of a failed run; it names ``path`` (and stdout is ``stdout`` if given)."""
    captured = capsys.readouterr()
    if stdout is not None:
        assert captured.out == stdout
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("graphcal: error: ") and str(path) in lines[0]
    assert "Traceback" not in captured.err
    return lines[0]


@pytest.mark.parametrize("resolve", [False, True])
def test_an_edited_result_json_is_refused_in_one_line(result_json, tmp_path, capsys, resolve):
    data = json.loads(result_json.read_text())
    data["parameters"]["a2"]["estimate"] += 1e-6
    result_json.write_text(json.dumps(data))
    out = tmp_path / "edited.html"
    assert _run(["report", str(result_json), "--html", str(out), "--markdown", str(tmp_path / "e.md")]
                + ["--resolve"] * resolve) == 2
    line = _one_line_error(capsys, result_json)
    assert "edited" in line and "a2" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]  # nothing half-written


def test_a_result_json_that_no_longer_reproduces_is_refused_by_resolve(result_json, tmp_path, capsys):
    data = json.loads(result_json.read_text())
    for block in (data["parameters"]["a2"], data["solution"]["estimates"]):
        if isinstance(block, dict):
            block["estimate"] += 1e-6
        else:
            block[data["solution"]["names"].index("a2")] += 1e-6
    result_json.write_text(json.dumps(data))
    assert _run(["report", str(result_json), "--resolve", "--html", str(tmp_path / "r.html")]) == 2
    line = _one_line_error(capsys, result_json)
    assert "dataset changed" in line and "a2" in line
    assert not (tmp_path / "r.html").exists()


def test_a_changed_dataset_is_refused_in_one_line(tmp_path, capsys):
    ds_dir = tmp_path / "ds"
    shutil.copytree(resolve_dataset(BUNDLED), ds_dir)
    json_path = solve(load_dataset(ds_dir)).write_json(tmp_path / "result.json")
    poses = ds_dir / "poses.csv"
    rows = list(csv.reader(poses.open()))
    column = rows[0].index("q2")
    rows[1][column] = repr(float(rows[1][column]) + 2e-4)
    with poses.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    assert _run(["report", str(json_path), "--html", str(tmp_path / "r.html")]) == 2
    assert "dataset changed" in _one_line_error(capsys, json_path)
    assert not (tmp_path / "r.html").exists()


@pytest.mark.parametrize("content", ["not json {", '{"robot": "irb140"}', "[1, 2]"])
def test_a_file_that_is_not_a_result_json_is_refused(tmp_path, capsys, content):
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    assert _run(["report", str(bad), "--html", str(tmp_path / "r.html")]) == 2
    assert "result JSON" in _one_line_error(capsys, bad)


def test_solve_flags_cannot_change_a_result_json(result_json, capsys):
    assert _run(["report", str(result_json), "--fix", "a6"]) == 2
    assert "--fix" in _one_line_error(capsys, result_json)


def test_missing_output_directory_is_refused_before_solving(tmp_path, capsys):
    target = tmp_path / "no" / "such" / "r.html"
    assert _run(["report", BUNDLED, "--html", str(target)]) == 2
    assert "does not exist" in _one_line_error(capsys, target, stdout="")


def test_the_text_report_is_the_section_model_in_plain_text(solved):
    """One section model, one renderer per format: the text report is :func:`render_text` of its sections,
    which share the statistics and the deviation table with the Markdown report's."""
    from graphcal.estimation.fit_report import text_sections
    from graphcal.estimation.report_sections import result_sections
    from graphcal.sections import Fields, Para, Section, Table, render_markdown, render_text

    result = solved[0]
    text = text_sections(result)
    assert result.report() == render_text(text)
    assert (result.report().startswith("[[Calibration]]\n    status ")
            and "\n[[Outliers]] (|residual| > " in result.report())
    md = {s.id: s for s in result_sections(result, images=False)}
    assert text[0].blocks[0] == md["statistics"].blocks[1] and isinstance(text[0].blocks[0], Fields)
    assert text[2].blocks[0] == md["deviations"].blocks[1]
    # the renderer: heading and note, fields aligned at '=', table columns by align and gaps, header kept
    demo = (Section("a", "A", (Fields((("x", "1"), ("long", "2"))), Para("p")), note="n", text_heading="T"),
            Section("b", "B", (Table(("h", "hh"), (("1", "22"), ("333", "4")), align="lr", gaps=(1,)),)))
    assert render_text(demo) == ("[[T]] (n)\n    x    = 1\n    long = 2\n    p\n"
                                 "[[B]]\n    h   hh\n    1   22\n    333  4\n")
    assert "| item | value |\n| --- | --- |\n| x | 1 |" in render_markdown("t", "s", demo, {})
