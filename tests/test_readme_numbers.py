"""The README's and docs' published timing and ranking figures match their committed data.

``bench/readme_tables.py`` rebuilds every marked region (``<!-- table: NAME -->`` ...
``<!-- end table -->``) from ``bench/results/*.json`` (the bench scripts' saved tables) and the
benchmark data (``docs/benchmark/**/results.parquet``). These tests read committed files only:
no benchmark runs, the same on any machine.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_generator():
    spec = importlib.util.spec_from_file_location(
        "readme_tables", ROOT / "bench" / "readme_tables.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gen = _load_generator()
README = (ROOT / "README.md").read_text(encoding="utf-8")
#: The README's regions that are tables on lines of their own (the rest are inline).
BLOCKS = [m.group("name") for m in gen.REGION.finditer(README) if m.group("body").startswith("\n")]


def _texts() -> dict[str, str]:
    return {name: (ROOT / name).read_text(encoding="utf-8") for name in gen.FILES}


def test_readme_and_docs_match_their_data():
    src = gen.Sources(ROOT)
    names = []
    for name, text in _texts().items():
        names += gen.regions(text)
        rendered = gen.render(text, src, name)
        stale = gen.differences(text, rendered)
        assert not stale, (
            f"{name}: regions {stale} differ from their data; run python bench/readme_tables.py"
        )
        assert rendered == text
    # the README's timing and ranking tables are among the regions
    for needed in ("targets", "gp", "gp-scale", "navigator", "blocks", "mission", "ranking"):
        assert needed in names
    assert "cc-mission" in names or "cc-missions" in names  # the 32-robot case, or both
    assert set(names) <= set(gen.REGIONS)


def _copy_tree(tmp_path: Path) -> Path:
    """The generated files and their data, copied to ``tmp_path`` (a repository of its own)."""
    for name in gen.FILES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / name, tmp_path / name)
    shutil.copytree(ROOT / gen.RESULTS, tmp_path / gen.RESULTS)
    for data in (gen.PAPER, gen.CC32):  # the benchmark data, its report and cross-check
        for path in (data, data.parent / "report.md", data.parent / "crosscheck.csv"):
            if (ROOT / path).is_file():
                (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(ROOT / path, tmp_path / path)
    return tmp_path


_NUMBER = re.compile(r"\d+\.\d+|\d+")


def _edit_first_number(body: str) -> str:
    """``body`` with its first number changed (its last digit plus one, 9 -> 0); a body with no
    number gets a word inserted."""
    m = _NUMBER.search(body)
    if m is None:
        return body.replace(" ", " not ", 1)
    digits = m.group(0)
    last = str((int(digits[-1]) + 1) % 10)
    return body[: m.start()] + digits[:-1] + last + body[m.end() :]


@pytest.mark.parametrize("region", BLOCKS)
def test_check_fails_when_a_published_number_is_edited(tmp_path, capsys, region):
    root = _copy_tree(tmp_path)
    assert gen.main(["--check", "--root", str(root)]) == 0
    readme = root / "README.md"
    text = readme.read_text(encoding="utf-8")
    m = next(m for m in gen.REGION.finditer(text) if m.group("name") == region)
    # a number of the table's first data row (after the header and alignment lines)
    lines = m.group("body").split("\n")
    start = m.start("body") + len("\n".join(lines[:3])) + 1
    edited = text[:start] + _edit_first_number(text[start : m.end("body")]) + text[m.end("body") :]
    assert edited != text
    readme.write_text(edited, encoding="utf-8")
    capsys.readouterr()
    assert gen.main(["--check", "--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert f"README.md: region '{region}' differs from its data" in out
    # rewriting restores the committed text
    assert gen.main(["--root", str(root)]) == 0
    assert readme.read_text(encoding="utf-8") == text


def test_an_edited_inline_number_is_found():
    text = _texts()["README.md"]
    inline = [m for m in gen.REGION.finditer(text) if not m.group("body").startswith("\n")]
    assert inline, "no inline region in the README"
    src = gen.Sources(ROOT)
    for m in inline:
        edited = (
            text[: m.start("body")] + _edit_first_number(m.group("body")) + text[m.end("body") :]
        )
        assert gen.differences(edited, gen.render(edited, src)) == [m.group("name")]


def test_missing_data_names_the_file_and_the_command(tmp_path):
    root = _copy_tree(tmp_path)
    (root / gen.RESULTS / "bench_gp.json").unlink()
    readme = (root / "README.md").read_text(encoding="utf-8")
    with pytest.raises(
        gen.DataError, match=r"bench_gp\.json is missing: run python bench/bench_gp"
    ):
        gen.render(readme, gen.Sources(root), "README.md")
    assert gen.main(["--check", "--root", str(root)]) == 2


def test_unknown_region_is_an_error():
    with pytest.raises(gen.DataError, match="unknown region 'bogus'"):
        gen.render("a <!-- table: bogus -->1<!-- end table --> b", gen.Sources(ROOT))


def test_every_saved_result_describes_its_machine_and_command():
    files = sorted((ROOT / gen.RESULTS).glob("*.json"))
    assert files
    for path in files:
        data = json.loads(path.read_text(encoding="utf-8"))
        assert data["script"] == path.stem
        assert data["command"].startswith("python bench/")
        m = data["machine"]
        assert m["cpu"] and m["logical_cores"] >= 1
        assert any(p["user_api"] == "blas" for p in m["threadpools"]), path.name
        for package in ("python", "numpy", "scipy", "numba", "swarmcov"):
            assert m["versions"][package], (path.name, package)
        for when in ("start", "end"):
            assert len(data["load_average"][when]) == 3
        assert re.fullmatch(r"[0-9a-f]{40}", data["git"]["commit"])
        assert data["tables"] or data["values"]
