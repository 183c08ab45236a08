"""The docs' estimator tables are generated from the registry: a page that differs from the code fails here."""

import re
from pathlib import Path

import pytest

from vbitools.estimation import ESTIMATORS, get_estimator
from vbitools.pipeline._doctables import main, marked_pages, render
from vbitools.estimation.registry import estimators_table, settings_table

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_pages_hold_the_generated_tables():
    pages = {path.name: path.read_text(encoding="utf-8") for path in marked_pages(DOCS)}
    assert "<!-- settings-table:start -->" in pages["scenarios.md"]
    assert "<!-- estimators-table:start -->" in pages["estimation.md"]


@pytest.mark.parametrize("page", [path.name for path in marked_pages(DOCS)])
def test_the_generated_tables_of_the_docs_agree_with_the_code(page):
    text = (DOCS / page).read_text(encoding="utf-8")
    assert render(text) == text, f"docs/{page} differs from the code: run python docs/_generate.py"


def _rows(table: str) -> list[list[str]]:
    """The body cells of a Markdown table (a bar escaped as \\| stays in its cell)."""
    lines = [line for line in table.splitlines()[2:] if line.startswith("|")]
    return [[cell.strip().replace("\\|", "|") for cell in re.split(r"(?<!\\)\|", line)[1:-1]] for line in lines]


def test_every_setting_of_every_estimator_has_its_default_in_the_table():
    # Read back from the Markdown, independently of how the table groups its rows.
    found = {}
    for key, names, accepts, unit, default, meaning in _rows(settings_table()):
        listed = list(ESTIMATORS) if names == "all" else re.findall(r"`([\w-]+)`", names)
        for name in listed:
            found[name, key.strip("`").removeprefix("estimator.")] = (default, unit, meaning)
    expected = {(name, key) for name, estimator in ESTIMATORS.items() for key in estimator.settings}
    assert set(found) == expected
    solver = get_estimator("mhe").settings["solver"]
    assert found["mhe", "solver"][0] == f'`"{solver.default}"`'
    assert found["dkf", "state_variance"][0] == "`4e-11`"
    assert found["akf", "input_variance"][0] == '`"auto"` (none in Python)'   # scenario default over Python's
    for (name, key), (_, unit, meaning) in found.items():
        assert (unit, meaning) == (get_estimator(name).settings[key].unit,
                                   " ".join(get_estimator(name).settings[key].description.split()))


def test_one_estimator_table_lists_its_settings_only():
    keys = [row[0].strip("`").removeprefix("estimator.") for row in _rows(settings_table("mhe"))]
    assert keys == list(get_estimator("mhe").settings)


def test_the_estimators_table_lists_every_estimator_in_order():
    rows = _rows(estimators_table())
    assert [row[0].strip("`") for row in rows] == list(ESTIMATORS)
    jis = rows[list(ESTIMATORS).index("jis")]
    assert jis[2] == "no" and jis[4] == "`zoh`"


def test_the_tool_rewrites_a_stale_page_and_check_reports_it(tmp_path, capsys):
    page = tmp_path / "page.md"
    page.write_text("intro\n<!-- settings-table mhe:start -->\nold table\n<!-- settings-table mhe:end -->\nend\n")
    assert main(["--check"], docs=tmp_path) == 1
    assert "page.md: differs from the code" in capsys.readouterr().out
    assert "old table" in page.read_text()                  # --check writes nothing
    assert main([], docs=tmp_path) == 0
    text = page.read_text()
    assert settings_table("mhe") in text and text.startswith("intro\n") and text.endswith("end\n")
    assert main(["--check"], docs=tmp_path) == 0
    page.write_text("<!-- no-such-table:start -->\n<!-- no-such-table:end -->\n")
    with pytest.raises(RuntimeError, match="no-such-table"):
        main(["--check"], docs=tmp_path)


def test_the_scenario_table_documents_exactly_the_keys_of_the_schema():
    # Read back from the page: a key the loader accepts and the table leaves out (or a documented key
    # it refuses) fails here.
    from vbitools.pipeline.scenario import _SCHEMA, _TOP_LEVEL

    text = (DOCS / "scenarios.md").read_text(encoding="utf-8")
    table = text[text.index("| Section.key |"):]
    table = table[:table.index("\n\n")]
    documented = {key for row in _rows(table) for key in re.findall(r"`([\w.*]+)`", row[0])}
    schema = set(_TOP_LEVEL) | {f"{section}.{key}" for section, keys in _SCHEMA.items() if keys for key in keys}
    free = {section for section, keys in _SCHEMA.items() if keys is None}   # checked by their builders
    assert free == {"vehicle", "estimator"}
    assert schema - documented == set()
    assert {key for key in documented - schema if key.split(".")[0] not in free} == set()
    assert {"vehicle.model", "estimator.method"} <= documented


def test_the_scenario_table_takes_its_defaults_from_the_code():
    from vbitools.pipeline.scenario import _DEFAULTS, scenario_table
    from vbitools.simulation.coupled import RunSettings

    rows = {row[0].strip("`"): row for row in _rows(scenario_table())}
    assert rows["run.entry_time"][2] == f"`{RunSettings(speed=1.0, time_step=1.0).entry_time:g}`"
    assert rows["bridge.length"][2] == "required"
    assert rows["estimator.method"][2] == f'`"{_DEFAULTS["estimator"]["method"]}"`'
    assert rows["bridge.length"][1] == "number, m"                       # type and unit of the schema
