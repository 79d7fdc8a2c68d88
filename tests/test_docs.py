"""The documentation stands alone and matches the code.

* ``docs/scenarios.md`` documents exactly the keys of the validator's table
  (``mmctrl.studies.scenario.SCENARIO_KEYS``) and every parameter of every registered controller;
* every relative link (and anchor) in the Markdown files resolves;
* no tracked file outside ``tests/`` points outside the repository.
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
from pathlib import Path

import pytest

from mmctrl.controllers import CONTROLLERS
from mmctrl.controllers.kinematic import KanayamaGains, TsaiGains
from mmctrl.studies.scenario import SCENARIO_KEYS

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS_MD = ROOT / "docs" / "scenarios.md"
MARKDOWN = [
    ROOT / "README.md",
    ROOT / "CONTRIBUTING.md",
    *sorted((ROOT / "docs").glob("*.md")),
    ROOT / "benchmarks" / "README.md",
    ROOT / "demos" / "README.md",
]
# names of files that live outside this repository (split so this file does not match)
FORBIDDEN = ("../" + "shared", "MODEL" + ".md", "PITFALLS" + ".md", "STYLE" + ".md")


def _tables(text: str) -> dict[str, list[list[str]]]:
    """Rows of every Markdown table, grouped by the first header cell (``key``, ...)."""
    out: dict[str, list[list[str]]] = {}
    header: str | None = None
    for line in text.splitlines():
        if not line.startswith("|"):
            header = None
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if header is None:
            header = cells[0]
            out.setdefault(header, [])
        elif not set(cells[0]) <= set("-: "):
            out[header].append(cells)
    return out


def _names(cell: str) -> list[str]:
    """Backticked names of a cell; ```eta1` … `eta5``` stands for eta1, eta2, ..., eta5."""
    names = re.findall(r"`([^`]+)`", cell)
    ranged = re.fullmatch(r"`(\w*?)(\d+)` … `(\w*?)(\d+)`", cell)
    if ranged and ranged.group(1) == ranged.group(3):
        stem = ranged.group(1)
        return [f"{stem}{i}" for i in range(int(ranged.group(2)), int(ranged.group(4)) + 1)]
    return names


def test_scenarios_md_documents_exactly_the_validator_keys():
    documented = [
        name for row in _tables(SCENARIOS_MD.read_text())["key"] for name in _names(row[0])
    ]
    twice = sorted({k for k in documented if documented.count(k) > 1})
    assert not twice, f"documented twice in docs/scenarios.md: {twice}"
    unknown = sorted(set(documented) - set(SCENARIO_KEYS))
    missing = sorted(set(SCENARIO_KEYS) - set(documented))
    assert not unknown, f"documented in docs/scenarios.md but unknown to the validator: {unknown}"
    assert not missing, f"known to the validator but not in docs/scenarios.md: {missing}"


def _toml_name(params: type, field: str) -> str:
    aliases = {v: k for k, v in getattr(params, "aliases", {}).items()}
    return aliases.get(field, field)


def test_scenarios_md_documents_every_controller_parameter():
    rows = _tables(SCENARIOS_MD.read_text())["parameter"]
    documented: dict[str, set[str]] = {}
    for row in rows:
        who = row[1]
        owners = set(CONTROLLERS) if who == "all" else set(_names(who))
        assert owners <= set(CONTROLLERS), f"unknown controller in {row[:2]}"
        for name in _names(row[0]):
            documented.setdefault(name, set()).update(owners)
    expected: dict[str, set[str]] = {}
    for name, (_, params) in CONTROLLERS.items():
        for f in dataclasses.fields(params):
            expected.setdefault(_toml_name(params, f.name), set()).add(name)
        for gains in (KanayamaGains, TsaiGains):
            for f in dataclasses.fields(gains):
                expected.setdefault(f"kinematic_gains.{f.name}", set()).add(name)
    assert set(documented) == set(expected), (
        f"undocumented: {sorted(set(expected) - set(documented))}; "
        f"not parameters: {sorted(set(documented) - set(expected))}"
    )
    for name, owners in expected.items():
        assert documented[name] == owners, f"{name}: documented for {documented[name]}"


def _segments_match(pattern: list[str], path: list[str]) -> bool:
    return len(pattern) == len(path) and all(p in ("*", k) for p, k in zip(pattern, path))


def _declared_paths(table: dict, prefix: list[str], patterns: list[list[str]]) -> list[str]:  # type: ignore[type-arg]
    """The dotted keys of ``table`` that no pattern of SCENARIO_KEYS matches (``*`` one key,
    ``NAME[]`` an array of tables); descends only where a pattern goes deeper."""
    bad = []
    for key, value in table.items():
        path = [*prefix, key]
        if not any(_segments_match(p, path) for p in patterns):
            bad.append(".".join(path))
            continue
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            array = [*prefix, f"{key}[]"]
            for item in value:
                bad += _declared_paths(item, array, patterns)
        elif isinstance(value, dict) and any(
            len(p) > len(path) and _segments_match(p[: len(path)], path) for p in patterns
        ):
            bad += _declared_paths(value, path, patterns)
    return bad


def test_every_example_key_of_the_builtin_scenarios_is_declared():
    """The shipped scenarios use only keys of SCENARIO_KEYS (the table docs/scenarios.md is
    checked against), key by key, and each loads under its own name."""
    from mmctrl.studies.scenario import BUILTIN_SCENARIOS, builtin_scenario_path, load_scenario

    patterns = [k.split(".") for k in SCENARIO_KEYS]
    assert _declared_paths({"controllers": {"x": {"y": 1}}, "bogus": 1}, [], patterns) == ["bogus"]
    assert BUILTIN_SCENARIOS
    for name in BUILTIN_SCENARIOS:
        scenario = load_scenario(name)
        assert scenario.name == name == builtin_scenario_path(name).stem
        assert _declared_paths(scenario.table, [], patterns) == [], name


# ------------------------------------------------------------------------------- links


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _without_code_blocks(text: str) -> str:
    text = re.sub(r"^```.*?^```", "", text, flags=re.M | re.S)
    return re.sub(r"(?:^(?: {4}|\t).*\n?)+", "", text, flags=re.M)


def _anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for heading in re.findall(r"^#{1,6} (.+)$", _without_code_blocks(path.read_text()), re.M):
        slug = _slug(heading)
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def _prose(text: str) -> str:
    """The text without code blocks and inline code (where links are not links)."""
    return re.sub(r"`[^`\n]*`", "", _without_code_blocks(text))


def _links(path: Path) -> list[str]:
    prose = _prose(path.read_text())
    targets = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)", prose)
    targets += re.findall(r"^\[[^\]]+\]:\s*(\S+)", prose, flags=re.M)
    targets += re.findall(r"<(?:img|a)\s[^>]*(?:src|href)=\"([^\"]+)\"", prose)
    return targets


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(path):
    assert path.is_file(), f"{path.relative_to(ROOT)} is missing"
    dangling = []
    for target in _links(path):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.exists():
            dangling.append(target)
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            dangling.append(f"{target} (no such heading)")
        elif not dest.is_relative_to(ROOT):
            dangling.append(f"{target} (outside the repository)")
    assert not dangling, f"{path.relative_to(ROOT)}: dangling links {dangling}"


def test_slugs_follow_github():
    assert _slug("1.2 The base of Fierro & Lewis (Case B)") == "12-the-base-of-fierro--lewis-case-b"
    assert _slug("Lyapunov monitors") == "lyapunov-monitors"


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, timeout=30
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.decode().split("\0") if p and not p.startswith("tests/")]


def test_nothing_points_outside_the_repository():
    hits = []
    for path in _tracked_files():
        if not path.is_file():
            continue
        data = path.read_bytes()
        for word in FORBIDDEN:
            if word.encode() in data:
                hits.append(f"{path.relative_to(ROOT)}: {word}")
    assert not hits, "files that cite documents outside the repository:\n" + "\n".join(hits)


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_tables_are_well_formed(path):
    """Every row of a table has the header's cell count (a bare | in a cell breaks it)."""
    bad = []
    width = None
    for number, line in enumerate(_without_code_blocks(path.read_text()).splitlines(), 1):
        if not line.startswith("|"):
            width = None
            continue
        cells = len(re.split(r"(?<!\\)\|", line.strip().strip("|")))
        if width is None:
            width = cells
        elif cells != width:
            bad.append(f"line {number}: {cells} cells, header {width}")
    assert not bad, f"{path.relative_to(ROOT)}: {bad}"
