"""report.md and report.html carry the same content; overrides are listed and flagged."""

from __future__ import annotations

import dataclasses
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from mmctrl.cli import main
from mmctrl.studies.scenario import load_scenario


class _Collect(HTMLParser):
    """Headings, table rows, list items, paragraphs and figure captions of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.title = ""
        self.headings: list[tuple[int, str]] = []
        self.rows: list[list[str]] = []
        self.items: list[str] = []
        self.paragraphs: list[str] = []
        self.captions: list[str] = []
        self.images = 0
        self._stack: list[str] = []
        self._text: list[str] = []
        self._row: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in ("title", "h1", "h2", "h3", "li", "p", "td", "th", "figcaption"):
            self._stack.append(tag)
            self._text = []
        elif tag == "tr":
            self._row = []
        elif tag == "img" and (dict(attrs).get("src") or "").startswith("data:image/png"):
            self.images += 1

    def handle_data(self, data: str) -> None:
        if self._stack:
            self._text.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "tr" and self._row is not None:
            self.rows.append(self._row)
            self._row = None
        if not self._stack or self._stack[-1] != tag:
            return
        self._stack.pop()
        text = "".join(self._text).strip()
        if tag == "title":
            self.title = text
        elif tag[0] == "h" and tag[1:].isdigit():
            self.headings.append((int(tag[1:]), text))
        elif tag in ("td", "th") and self._row is not None:
            self._row.append(text)
        elif tag == "li":
            self.items.append(text)
        elif tag == "p":
            self.paragraphs.append(text)
        elif tag == "figcaption":
            self.captions.append(text)


def _markdown(text: str) -> dict[str, list]:  # type: ignore[type-arg]
    out: dict[str, list] = {"headings": [], "rows": [], "items": [], "quotes": [], "figs": []}  # type: ignore[type-arg]
    for line in text.splitlines():
        if m := re.match(r"^(#+) (.*)$", line):
            out["headings"].append((len(m[1]), m[2]))
        elif line.startswith("|") and not line.startswith("|---"):
            cells = re.split(r"(?<!\\)\|", line.strip()[1:-1])
            out["rows"].append([c.strip().replace("\\|", "|") for c in cells])
        elif line.startswith("- "):
            out["items"].append(re.sub(r"\*\*|`", "", line[2:]))
        elif line.startswith("> "):
            out["quotes"].append(line[2:].strip("* "))
        elif m := re.match(r"^!\[(.*)\]\((.*)\)$", line):
            out["figs"].append(m[1])
    return out


@pytest.fixture(scope="module")
def case_b_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "b"
    argv = ["compare", "case-b", "--controllers", "ctc,hsmnn", "--duration", "0.1"]
    argv += ["--set", "controllers.hsmnn.k_v=5", "--studies", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    return out


def test_html_carries_everything_of_the_markdown(case_b_report: Path) -> None:
    md = _markdown((case_b_report / "report.md").read_text(encoding="utf-8"))
    page = _Collect()
    page.feed((case_b_report / "report.html").read_text(encoding="utf-8"))
    assert page.title == "mmctrl report: case-b"
    assert md["headings"][0] == (1, "mmctrl report: case-b")
    assert page.headings == md["headings"]
    titles = [h for _, h in md["headings"]]
    for section in ("Scenario overrides", "The paper's claims", "Notes", "Studies"):
        assert section in titles
    assert "Controller parameters (as resolved on the robot)" in titles
    assert any(t.startswith("HSMNN: proportional gain k_v") for t in titles)
    # every table row of the markdown (runs and both studies, 5 values each, and the claims
    # under every reading: 6 SSE claims x 3 readings + 2 others, with a header) is in the page
    assert len(md["rows"]) == 3 + 2 * 6 + 1 + 6 * 3 + 2
    assert page.rows == md["rows"]
    # every list item: overrides, claims, notes, parameters
    assert page.items == md["items"]
    assert "controllers.hsmnn.k_v = 5" in page.items and "duration = 0.1" in page.items
    params = [i for i in page.items if i.startswith("hsmnn: ")]
    assert len(params) == 1 and "k_v = 5" in params[0]
    # the banner: before the content and again before the notes written for the defaults
    banner = [p for p in page.paragraphs if p.startswith("overrides in force:")]
    assert len(banner) == 2 and md["quotes"] == banner
    assert "controllers.hsmnn.k_v = 5" in banner[0] and "shipped defaults" in banner[0]
    assert page.captions == md["figs"] and page.images == len(md["figs"]) >= 8


def test_overrides_are_recorded_everywhere(case_b_report: Path) -> None:
    metrics = json.loads((case_b_report / "metrics.json").read_text())
    assert metrics["overrides"] == {"controllers.hsmnn.k_v": 5, "duration": 0.1}
    scenario = load_scenario("case-b")
    assert scenario.overrides == () and scenario.override_lines() == []
    assert scenario.with_value("name", "x").override_dict() == {"name": "x"}
    changed = scenario.with_value("duration", 2.0).with_value("dt", 0.002)
    changed = changed.with_value("duration", 3.0)
    assert changed.overrides == (("dt", 0.002), ("duration", 3.0))
    assert changed.override_lines() == ["dt = 0.002", "duration = 3.0"]


def test_no_banner_without_overrides(tmp_path: Path) -> None:
    from mmctrl.reports.report import write_report
    from mmctrl.studies.experiment import run_scenario
    from mmctrl.studies.scenario import Scenario

    base = load_scenario("case-b").with_value("duration", 0.05)
    scenario = Scenario(base.table, base.source, base.base_dir)  # as if read from the file
    results = run_scenario(scenario, ["ctc"])
    md, page = write_report(scenario, results, tmp_path, {}, notes=["a note"])
    text = md.read_text()
    assert "overrides in force" not in text and "Scenario overrides" not in text
    assert "<title>mmctrl report: case-b</title>" in page.read_text()


def test_arm_figures_per_arm_with_units(
    tmp_path: Path, case_b_report: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mmctrl.reports.plotting as plotting

    labels: dict[str, list[str]] = {}
    save = plotting._save

    def spy(fig, path):  # type: ignore[no-untyped-def]
        labels[Path(path).stem] = [ax.get_ylabel() for ax in fig.axes if ax.get_visible()]
        labels[Path(path).stem + ".titles"] = [ax.get_title() for ax in fig.axes]
        return save(fig, path)

    monkeypatch.setattr(plotting, "_save", spy)
    monkeypatch.setenv("MMCTRL_FIGURE_WORKER", "0")  # drawn here, where the spy is
    out = tmp_path / "a"
    argv = ["compare", "case-a", "--duration", "0.05", "--no-studies", "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    for key in ("arm_errors", "arm_torques"):
        assert (out / f"{key}.png").is_file()
    joints = ["right_arm_joint1", "right_arm_joint2", "left_arm_joint1", "left_arm_joint2"]
    assert sorted(labels["arm_errors"]) == sorted(f"z {j} [rad]" for j in joints)
    assert sorted(labels["arm_torques"]) == sorted(f"tau {j} [N m]" for j in joints)
    assert {"arm right", "arm left"} <= set(labels["arm_errors.titles"])
    md = (out / "report.md").read_text()
    assert "(arm_errors.png)" in md and "(arm_torques.png)" in md
    # every controller of the run is drawn in each panel
    meta = json.loads((out / "metrics.json").read_text())
    assert len(meta["controllers"]) >= 2
    # Case B has no arms: no arm figure, none in the report
    assert not list(case_b_report.glob("arm_*.png"))
    assert "arm_" not in (case_b_report / "report.md").read_text()


def test_arm_figures_prismatic_units(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import numpy as np

    import mmctrl.reports.plotting as plotting
    from mmctrl.reports.plotting import figure_arm_errors, figure_arm_torques
    from mmctrl.signals.log import SimulationLog
    from mmctrl.studies.experiment import RunResult

    n = 5
    meta = {
        "coordinate_names": ["x", "y", "theta", "w_r", "w_l", "lift"],
        "eta_names": ["v", "omega", "lift"],
        "arms": {"torso": ["lift"]},
        "joint_units": {"lift": "m"},
    }
    log = SimulationLog(
        t=np.linspace(0, 1, n),
        coords=np.zeros((n, 6)),
        eta=np.zeros((n, 3)),
        tau=np.ones((n, 3)),
        ref_pose=np.zeros((n, 3)),
        ref_velocity=np.zeros((n, 2)),
        q_d=np.ones((n, 1)),
        dq_d=np.zeros((n, 1)),
        signals={},
        meta=meta,
    )
    results = {"ctc": RunResult("ctc", log, {})}
    labels: list[str] = []
    save = plotting._save

    def spy(fig, path):  # type: ignore[no-untyped-def]
        labels.extend(ax.get_ylabel() for ax in fig.axes)
        return save(fig, path)

    monkeypatch.setattr(plotting, "_save", spy)
    assert figure_arm_errors(results, tmp_path / "e.png") == tmp_path / "e.png"
    assert figure_arm_torques(results, tmp_path / "t.png") == tmp_path / "t.png"
    assert labels == ["z lift [m]", "tau lift [N]"]
    no_arms = dict(meta, eta_names=["v", "omega"], arms={}, joint_units={})
    log2 = dataclasses.replace(log, eta=np.zeros((n, 2)), q_d=np.zeros((n, 0)), meta=no_arms)
    assert figure_arm_errors({"ctc": RunResult("ctc", log2, {})}, tmp_path / "x.png") is None
    assert not (tmp_path / "x.png").exists()


def test_sweep_report_html_units_and_setup(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import mmctrl.studies.sweep.report as sweep_report

    labels: list[str] = []
    save = sweep_report._save

    def spy(fig, path, plt):  # type: ignore[no-untyped-def]
        labels.extend(lab for ax in fig.axes for lab in (ax.get_xlabel(), ax.get_ylabel()))
        return save(fig, path, plt)

    monkeypatch.setattr(sweep_report, "_save", spy)
    out = tmp_path / "sweep"
    argv = ["sweep", "case-b", "--samples", "3", "--controllers", "ctc,hsmnn", "--workers", "1"]
    argv += ["--vary", "uncertainty.0.link_mass.base_link=uniform(0,40)"]
    argv += ["--set", "uncertainty.0.time=0.05", "--duration", "0.1", "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    assert capsys.readouterr().out == ""  # --quiet: nothing when every run is fine
    assert (out / "report.html").is_file()
    expected = {"uncertainty.0.time": 0.05, "duration": 0.1}
    spec = json.loads((out / "sweep.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    for record in (spec, summary):
        assert (record["duration"], record["dt"], record["overrides"]) == (0.1, 0.001, expected)
    md_text = (out / "report.md").read_text()
    assert "0.1 s at dt = 0.001 s per run" in md_text
    assert "- `uncertainty.0.time = 0.05`" in md_text and "- `duration = 0.1`" in md_text
    md = _markdown(md_text)
    page = _Collect()
    page.feed((out / "report.html").read_text())
    assert page.title == "Sweep of case-b" and page.headings == md["headings"]
    assert page.rows == md["rows"] and page.items == md["items"]
    assert page.captions == md["figs"] and page.images == len(md["figs"]) == 5
    assert any("0.1 s at dt = 0.001 s" in p for p in page.paragraphs)
    # every axis carries a unit, but the box plots' categorical controller axis
    assert labels and all("[" in lab for lab in labels if lab != "controller")
    assert "uncertainty.0.link_mass.base_link [kg]" in labels
    assert "SSE position [m² s, rad² s]" in labels


def test_varied_key_labels_have_units() -> None:
    from mmctrl.studies.sweep.report import key_label

    assert key_label("initial.pose.2") == "initial.pose.2 [deg]"
    assert key_label("reference.base.center.0") == "reference.base.center.0 [m]"
    assert key_label("reference.arms.right.frequency") == "reference.arms.right.frequency [rad/s]"
    assert key_label("uncertainty.1.link_inertia.base_link").endswith("[kg m²]")
    assert key_label("controllers.hsmnn.k_v") == "controllers.hsmnn.k_v [SI]"


def test_skipped_studies_are_said(tmp_path: Path) -> None:
    from mmctrl.reports.report import write_report
    from mmctrl.studies.experiment import run_scenario

    scenario = load_scenario("case-b").with_value("duration", 0.05)
    md, _ = write_report(scenario, run_scenario(scenario, ["ctc"]), tmp_path, {})
    text = md.read_text()
    assert "## Studies" in text and "2 studies (10 runs) were not run" in text
    assert "`mmctrl compare case-b --studies` runs them" in text


def test_compare_runs_the_studies_only_when_asked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``compare`` alone runs no study (their runs were most of its time) and its report
    says so; ``--studies`` runs them and the report says where their numbers come from."""
    from mmctrl.studies import parameter

    ran: list[int] = []
    real = parameter.run_studies

    def counted(scenario, studies, **kw):
        ran.append(len(studies))
        return real(scenario, studies, **kw)

    monkeypatch.setattr(parameter, "run_studies", counted)
    argv = ["compare", "case-b", "--controllers", "ctc", "--duration", "0.02", "--quiet"]
    argv += ["--no-figures"]
    assert main([*argv, "--out", str(tmp_path / "plain")]) == 0
    assert ran == []
    text = (tmp_path / "plain" / "report.md").read_text()
    assert "were not run for this report" in text and "Where these numbers come from" not in text
    assert main([*argv, "--studies", "--out", str(tmp_path / "studies")]) == 0
    assert ran == [2]
    text = (tmp_path / "studies" / "report.md").read_text()
    assert "Where these numbers come from: runs made for this report" in text
    assert "were not run" not in text


def test_thinned_series_keep_every_pixel_columns_extremes() -> None:
    import numpy as np

    from mmctrl.reports.plotting import thinned

    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 10.0, 10001)
    y = np.cumsum(rng.normal(size=t.size))
    y[1234] = 1e3  # a spike
    tx, ty = thinned(t, y, 700)
    assert len(ty) <= 4 * 700 + 4 and np.all(np.diff(tx) >= 0)
    assert (tx[0], ty[0], tx[-1], ty[-1]) == (t[0], y[0], t[-1], y[-1])
    assert ty.max() == 1e3 and ty.min() == y.min()
    size = -(-t.size // 700)
    for start in range(0, t.size, size):  # every run of samples keeps its extremes
        kept = ty[(tx >= t[start]) & (tx <= t[min(start + size, t.size) - 1])]
        assert kept.max() == y[start : start + size].max()
        assert kept.min() == y[start : start + size].min()
    short = y[:2000]
    assert thinned(t[:2000], short, 700)[1] is short  # few samples per column: as is
    y[500] = np.nan  # a diverged run's tail: as is
    assert thinned(t, y, 700)[1] is y


def test_a_thinned_line_draws_the_same_pixels() -> None:
    import numpy as np

    import mmctrl.reports.plotting as plotting

    t = np.linspace(0.0, 10.0, 20001)
    y = np.sin(3.0 * t) * np.exp(-t / 4.0)
    y[300] = 3.0  # a one-tick spike must survive

    def raster(x: np.ndarray, v: np.ndarray) -> np.ndarray:
        fig, ax = plotting._subplots(figsize=(7.0, 3.5))
        ax.plot(x, v, lw=0.9)
        ax.set_xlim(0.0, 10.0)
        ax.set_ylim(-1.5, 3.5)
        fig.set_dpi(plotting.DPI)
        fig.canvas.draw()
        pixels = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
        plotting.plt.close(fig)
        return pixels

    full = raster(t, y)
    tx, ty = plotting.thinned(t, y, int(7.0 * plotting.DPI))
    assert len(tx) < len(t) / 4
    difference = np.abs(raster(tx, ty) - full).max(axis=2)
    assert (difference > 64).mean() < 1e-3  # antialiasing at a few joins at most


def test_fixed_layouts_keep_every_label_inside_and_apart(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No tight-layout pass: the fixed margins must still hold every tick label, axis label
    and title inside the figure, and no two panels' labels may overlap (Case A: arms,
    two columns; Case B: stacked panels, a row of three)."""
    import mmctrl.reports.plotting as plotting
    from mmctrl.studies.experiment import run_scenario

    checked: list[str] = []

    def check(fig, path):  # type: ignore[no-untyped-def]
        plotting._fixed_layout(fig)  # as _save places the axes
        renderer = fig.canvas.get_renderer()
        frame = fig.bbox
        boxes = [ax.get_tightbbox(renderer) for ax in fig.axes if ax.get_visible()]
        for box in boxes:
            assert box.x0 >= frame.x0 - 1 and box.y0 >= frame.y0 - 1, path
            assert box.x1 <= frame.x1 + 1 and box.y1 <= frame.y1 + 1, path
        for i, a in enumerate(boxes):
            for b in boxes[i + 1 :]:
                overlap_w = min(a.x1, b.x1) - max(a.x0, b.x0)
                overlap_h = min(a.y1, b.y1) - max(a.y0, b.y0)
                assert min(overlap_w, overlap_h) <= 1, path
        checked.append(Path(path).stem)
        # the layout is what is checked: the PNG itself (a quarter of this test's time) is
        # not written; every other figure test writes through _save
        plotting.plt.close(fig)
        return path

    monkeypatch.setattr(plotting, "_save", check)
    for case, names in (("case-a", ["hsmnn"]), ("case-b", ["ctc", "bsc"])):
        scenario = load_scenario(case).with_value("duration", 0.02)
        (tmp_path / case).mkdir()
        plotting.all_figures(run_scenario(scenario, names), tmp_path / case)
    assert {"arm_errors", "arm_torques", "performance", "sliding", "sse", "xy"} <= set(checked)


def test_a_run_without_sliding_surfaces_draws_no_sliding_figure(tmp_path: Path) -> None:
    from mmctrl.reports.plotting import all_figures
    from mmctrl.studies.experiment import run_scenario

    scenario = load_scenario("case-b").with_value("duration", 0.05)
    written = all_figures(run_scenario(scenario, ["ctc"]), tmp_path)
    assert "sliding.png" not in written and not (tmp_path / "sliding.png").exists()
    assert {"xy.png", "sse.png", "torques.png"} <= set(written)


def test_one_controller_has_no_performance_comparison_two_have(tmp_path: Path) -> None:
    """``performance`` compares the controllers' SSE and effort: a run of one controller
    draws none (its numbers are in metrics.json), a comparison of two does."""
    from mmctrl.reports.plotting import all_figures
    from mmctrl.studies.experiment import run_scenario

    scenario = load_scenario("case-b").with_value("duration", 0.05)
    (tmp_path / "one").mkdir()
    (tmp_path / "two").mkdir()
    one = all_figures(run_scenario(scenario, ["ctc"]), tmp_path / "one")
    two = all_figures(run_scenario(scenario, ["ctc", "bsc"]), tmp_path / "two")
    assert "performance.png" not in one and not (tmp_path / "one" / "performance.png").exists()
    assert "performance.png" in two and (tmp_path / "two" / "performance.png").stat().st_size > 0


def test_prepared_figures_draw_the_same_bytes() -> None:
    """:func:`prepare` makes the fixed figures' axes ahead (the worker does it while the
    command simulates): the PNG bytes are those of a drawing without it, figure by figure
    in any order; an unknown figure is refused."""
    from mmctrl.reports import plotting
    from mmctrl.studies.experiment import run_scenario

    scenario = load_scenario("case-b").with_value("duration", 0.05)
    results = run_scenario(scenario, ["ctc", "smnn"])
    plain = plotting.render_figures(results)
    assert {"performance.png", "sliding.png", "errors.png"} <= set(plain)
    plotting.prepare()
    files = plotting.largest_first(plotting.figure_files(results))
    assert files[0] in ("arm_errors.png", "arm_torques.png")  # the most axes
    one_by_one: dict[str, bytes] = {}
    for file in files:
        one_by_one.update(plotting.render_figures(results, [file]))
    assert one_by_one == plain
    with pytest.raises(ValueError, match="no figure"):
        plotting.render_figures(results, ["nope.png"])


def test_a_report_without_figures_imports_no_matplotlib(tmp_path: Path) -> None:
    """``compare --no-figures`` wrote its report after importing matplotlib (about 1 s
    of CPU) for the figures' captions."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from mmctrl.cli import main\n"
        f"argv = ['compare', 'case-b', '--controllers', 'ctc', '--duration', '0.01',"
        f" '--no-figures', '--quiet', '--out', {str(tmp_path)!r}]\n"
        "assert main(argv) == 0\n"
        "print('matplotlib' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "False"
    assert (tmp_path / "report.md").is_file()
