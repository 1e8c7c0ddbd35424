"""``cathlog report``: every output, traced back to the recordings, and read in a browser."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from cathlog.analysis import plots, synthetic
from cathlog.analysis import tables as tb
from cathlog.analysis.report import ReportConfig, write_report
from cathlog.analysis.runs import load_runs
from cathlog.analysis.study import CONVERGENCE, StudyConfig, analyse
from cathlog.cli import main
from cathlog.errors import ConfigError
from cathlog.record import reader
from tests.analysis.browser import find_chromium, load_page
from tests.analysis.conftest import EPISODES, crossing, summary, write_summaries

CHROMIUM = find_chromium()


@pytest.fixture(scope="session")
def inputs(study_dir, tmp_path_factory) -> list[Path]:
    """The synthetic training study and two evaluation runs in another phantom."""
    evals = tmp_path_factory.mktemp("eval")
    for algorithm in ("sac", "sac-eil-gail"):
        synthetic.write_run(
            evals / f"{algorithm}.mcap",
            algorithm,
            0,
            episodes=20,
            phantom="arch",
            kind="eval",
            train_phantom="renal",
        )
    return [study_dir, evals]


@pytest.fixture(scope="session")
def report_dir(inputs, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report")
    write_report(ReportConfig(inputs=tuple(map(str, inputs)), out=str(out)))
    return out


def test_every_output_is_written(report_dir):
    for name in (
        "report.html",
        "report.md",
        "table.csv",
        "table.tex",
        "pvalues.csv",
        "runs.csv",
        "inputs.csv",
        "study.rrd",
        "report-config.json",
    ):
        assert (report_dir / name).stat().st_size > 0, name
    figures = {p.name for p in (report_dir / "figures").iterdir()}
    for kind in ("errors", "metrics", "kpis", "reward", "learning", "convergence"):
        assert {f"{kind}-train-renal.png", f"{kind}-train-renal.svg"} <= figures, kind
    assert {"errors-eval-arch-from-renal.png", "eval-success.png"} <= figures


def test_inputs_are_listed_with_their_hashes(report_dir, inputs):
    listed = pd.read_csv(report_dir / "inputs.csv")
    files = sorted(p for root in inputs for p in Path(root).rglob("*.mcap"))
    assert sorted(map(Path, listed["path"])) == [f.resolve() for f in files]
    for row in listed.itertuples():
        assert row.sha256 == hashlib.sha256(Path(row.path).read_bytes()).hexdigest()
    markdown = (report_dir / "report.md").read_text()
    assert all(h in markdown for h in listed["sha256"])


def test_table_numbers_trace_back_to_the_recordings(report_dir):
    table = pd.read_csv(report_dir / "table.csv")
    runs = pd.read_csv(report_dir / "runs.csv")
    sac = table[(table["section"] == "learning") & (table["algorithm"] == "sac")].iloc[0]
    mine = runs[(runs["section"] == "learning") & (runs["algorithm"] == "sac")]
    assert sac["runs"] == 3 and sac["episodes"] == 3 * EPISODES
    rates = []
    for files in mine["files"]:
        episodes = reader.read_episodes(files.split(";"))
        rates.append(episodes["success"].mean())
        row = mine[mine["files"] == files].iloc[0]
        assert row["avg_steps"] == pytest.approx(episodes["length"].mean())
        assert row["avg_time_s"] == pytest.approx(episodes["sim_time_s"].mean())
    assert sac["success_rate"] == pytest.approx(np.mean(rates))
    assert sac["success_rate_low"] <= sac["success_rate"] <= sac["success_rate_high"]
    assert sac["successes"] == mine["successes"].sum()


def test_table_tex_is_booktabs_like_table_i(report_dir):
    tex = (report_dir / "table.tex").read_text()
    assert tex.count(r"\toprule") == 2 and r"\midrule" in tex and r"\bottomrule" in tex
    assert "Avg. Error (px)" in tex and "flanked by 5 consecutive" in tex
    assert "sac-eil-gail & 3 & 40 &" in tex
    assert "Evaluation: the final policy alone" in tex


def test_pvalues_hold_the_planned_tests(report_dir):
    p = pd.read_csv(report_dir / "pvalues.csv", keep_default_na=False, na_values=[""])
    learning = p[p["section"] == "learning"]
    mwu = learning[learning["test"] == "mann-whitney-u"]
    assert set(mwu["proposed"]) == {"sac-eil-gail"} and set(mwu["other"]) == {"sac", "sac-eil"}
    # Holm: adjusted >= raw, and with 3 vs 3 runs no p below the exact minimum 0.1
    tested = mwu.dropna(subset=["p"])
    assert (tested["p_holm"] >= tested["p"] - 1e-12).all() and (tested["p"] >= 0.1 - 1e-9).all()
    assert set(learning["test"]) == {"kruskal-wallis", "mann-whitney-u", "log-rank"}
    assert np.allclose(mwu["p_min"].dropna(), 0.1)
    assert (mwu.loc[mwu["p"].isna(), "note"] != "").all()  # every untested row says why
    markdown = (report_dir / "report.md").read_text()
    assert "the smallest two-sided Mann-Whitney p these runs allow is 0.1" in markdown
    assert "cannot appear with this many seeds" in markdown


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium: apt-get install chromium to run it")
def test_report_html_loads_every_figure_in_chromium(report_dir):
    page = load_page(report_dir / "report.html", CHROMIUM)
    pngs = list((report_dir / "figures").glob("*.png"))
    assert len(page["images"]) == len(pngs) >= 10
    assert all(i["complete"] and i["width"] > 100 for i in page["images"]), page["images"]
    assert page["errors"] == []


def test_the_same_recordings_write_the_same_report(report_dir, inputs, tmp_path):
    write_report(ReportConfig(inputs=tuple(map(str, inputs)), out=str(tmp_path), rrd=False))
    for name in ("table.csv", "pvalues.csv", "table.tex", "report.md", "report.html"):
        assert (tmp_path / name).read_bytes() == (report_dir / name).read_bytes(), name
    for png in (report_dir / "figures").glob("*.*"):
        assert (tmp_path / "figures" / png.name).read_bytes() == png.read_bytes(), png.name


def test_separated_runs_get_stars_and_similar_runs_ns(tmp_path):
    """6 seeds each: the exact minimum p is 2/924; with one comparison, Holm keeps it: **."""
    for seed in range(6):
        good = [summary(e, True, errors=[crossing(5.0 + seed, 2.0)]) for e in range(4)]
        bad = [summary(e, e != 0, errors=[crossing(40.0 + seed, 9.0)]) for e in range(4)]
        write_summaries(tmp_path / f"g{seed}.mcap", good, algorithm="sac-eil-gail", seed=seed)
        write_summaries(tmp_path / f"b{seed}.mcap", bad, algorithm="sac", seed=seed)
    study = analyse(load_runs([tmp_path]))
    t = study.tests.set_index(["metric", "test"])
    error = t.loc[("avg_error_px", "mann-whitney-u")]
    assert error["p"] == pytest.approx(2 / 924) and error["stars"] == "**"
    assert error["prob_improvement"] == 1.0
    assert t.loc[("avg_time_s", "mann-whitney-u")]["note"] == "every run has the same value"
    assert t.loc[("success_rate", "mann-whitney-u")]["stars"] == "**"


def test_one_run_without_success_still_reports_with_untestable_tests(tmp_path):
    write_summaries(tmp_path / "runs" / "run.mcap", [summary(e, False) for e in range(6)])
    out = tmp_path / "report"
    report = write_report(ReportConfig(inputs=(str(tmp_path / "runs"),), out=str(out)))
    p = pd.read_csv(out / "pvalues.csv", keep_default_na=False, na_values=[""])
    assert p["p"].isna().all() and (p["note"] != "").all()
    assert "Only one algorithm here" in (out / "report.md").read_text()
    assert any("no junction crossing was measured" in n for n in report.study.notes)
    table = pd.read_csv(out / "table.csv")
    assert table["success_rate"].tolist() == [0.0] and math.isnan(table["avg_error_px"][0])
    if CHROMIUM is not None:
        page = load_page(out / "report.html", CHROMIUM)
        assert page["errors"] == [] and all(i["width"] > 0 for i in page["images"])


def test_report_verb_and_its_errors(tmp_path, capsys, study_dir):
    assert main(["report", str(tmp_path / "missing"), "--out", str(tmp_path / "r")]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty"), "--out", str(tmp_path / "r")]) == 2
    assert "holds no .mcap recording" in capsys.readouterr().err
    good = next(study_dir.rglob("*.mcap"))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    assert main(["report", str(cut), "--out", str(tmp_path / "r")]) == 2
    assert f"cathlog recover {cut}" in capsys.readouterr().err
    assert main(["report", str(good), "--out", str(tmp_path / "r"), "--bootstrap", "5"]) == 2
    assert "--bootstrap must be >= 100" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="--aggregate"):
        StudyConfig(aggregate="median")


def test_the_training_block_comes_first_and_table_i_names_its_success_columns(report_dir):
    page = (report_dir / "report.html").read_text()
    assert page.index("<h2>Training in renal</h2>") < page.index("<h2>Evaluation in arch")
    for text in (page, (report_dir / "report.md").read_text()):
        assert "| Flanked success | Plain success |" in text or (
            "<th>Flanked success</th><th>Plain success</th>" in text
        )
    p = pd.read_csv(report_dir / "pvalues.csv", keep_default_na=False, na_values=[""])
    assert p["section"].iloc[0] == "learning"


def test_a_run_with_plain_but_no_flanked_success_shows_both(tmp_path):
    """3 of 12 episodes succeed, never 11 in a row: 0/12 flanked beside 3/12 plain."""
    runs = [summary(e, e in (2, 6, 9)) for e in range(12)]
    write_summaries(tmp_path / "run.mcap", runs)
    study = analyse(load_runs([tmp_path]))
    (row,) = tb.table_i(study, study.blocks[0])
    columns = dict(zip(tb.TABLE_I_HEADER, row, strict=True))
    assert columns["Flanked success"] == "0.00% (0/12)"
    assert columns["Plain success"] == "25.00% (3/12)"


def test_pvalues_n1_n2_are_runs_per_group_in_every_row(report_dir):
    p = pd.read_csv(report_dir / "pvalues.csv", keep_default_na=False, na_values=[""])
    learning = p[p["section"] == "learning"]
    kruskal = learning[learning["test"] == "kruskal-wallis"]
    assert kruskal["n1"].isna().all() and kruskal["n2"].isna().all()
    assert (kruskal["groups"] == 3).all() and (kruskal["runs"] == 9).all()
    pairs = learning[learning["test"] != "kruskal-wallis"]
    assert (pairs["n1"] == 3).all() and (pairs["n2"] == 3).all()
    assert (pairs["groups"] == 2).all() and (pairs["runs"] == 6).all()


def _converging(episodes: int, converges: bool) -> list:
    """Converges after 5 failures, or succeeds every other episode (never converges)."""
    return [summary(e, e >= 5 if converges else e % 2 == 0) for e in range(episodes)]


def test_never_converged_runs_are_drawn_censored_in_the_kpi_figure(tmp_path):
    for seed in range(2):
        write_summaries(
            tmp_path / f"g{seed}.mcap", _converging(30, True), algorithm="sac-eil-gail", seed=seed
        )
        write_summaries(
            tmp_path / f"b{seed}.mcap", _converging(30, False), algorithm="sac", seed=seed
        )
    study = analyse(load_runs([tmp_path]))
    (block,) = study.blocks
    fig = plots.kpi_comparison(study, block)
    ax = fig.axes[0]
    k = [t.get_text() for t in ax.get_xticklabels()].index(
        plots._label(CONVERGENCE).replace(" (", "\n(", 1)
    )
    bars = {c.get_label(): c for c in ax.containers}
    assert bars["sac"].patches[k].get_height() == 0  # no measured bar for the censored runs
    assert bars["sac-eil-gail"].patches[k].get_height() > 0  # converged: a plain bar
    hollow = [line for line in ax.get_lines() if line.get_marker() == "^" and line.get_xdata().size]
    assert len(hollow) == 1 and hollow[0].get_markerfacecolor() == "none"
    assert hollow[0].get_ydata()[0] == pytest.approx(1.0)  # at the censoring bound, 30 of 30
    assert plots.CENSORED_LABEL in [t.get_text() for t in ax.get_legend().get_texts()]
    plt.close(fig)


def test_learning_curves_tick_whole_episodes(tmp_path):
    # 5 or 20 episodes: matplotlib's own ticks would fall at 2.5, 7.5, ...
    write_summaries(tmp_path / "a.mcap", _converging(5, True), seed=0)
    write_summaries(tmp_path / "b.mcap", _converging(20, True), algorithm="td3", seed=0)
    study = analyse(load_runs([tmp_path]))
    for draw in (plots.learning_curves, plots.reward_curves):
        fig = draw(study, study.blocks[0])
        ticks = fig.axes[0].get_xticks()
        assert len(ticks) > 2 and all(float(t).is_integer() for t in ticks), ticks
        plt.close(fig)


def test_an_algorithm_the_report_never_heard_of_gets_its_rows_figures_and_views(tmp_path):
    """A name added to the registry later is reported like the paper's six."""
    from cathlog.analysis.rrd import study_blueprint

    for algorithm in ("sac", "sac-brand-new"):
        write_summaries(tmp_path / f"{algorithm}.mcap", _converging(12, True), algorithm=algorithm)
    study = analyse(load_runs([tmp_path]))
    (block,) = study.blocks
    assert [row[0] for row in tb.table_i(study, block)] == ["sac", "sac-brand-new"]
    fig = plots.kpi_comparison(study, block)
    assert {c.get_label() for c in fig.axes[0].containers} >= {"sac", "sac-brand-new"}
    plt.close(fig)
    views = [v.origin for tab in study_blueprint(study).root_container.contents for v in _all(tab)]
    assert "train-renal/histogram/sac-brand-new" in views


def _all(container) -> list:
    import rerun.blueprint as rrb

    out = []
    for part in container.contents:
        out += _all(part) if isinstance(part, rrb.Container) else [part]
    return out
