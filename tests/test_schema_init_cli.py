"""``bluerov schema`` and ``bluerov init``: JSON Schemas an editor can use, configs to edit."""

import json
import tomllib

import jsonschema
import pytest
from conftest import ROOT
from typer.testing import CliRunner

from bluerov_cli.cli import SchemaKind, app
from bluerov_cli.config import SCHEMA_KINDS, detect_kind
from bluerov_cli.shipped import shipped_files

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])

SHIPPED = {"case": "cases", "gains": "gains", "vehicle": "vehicles", "objective": "objectives",
           "sweep": "sweeps"}
"""Where the shipped files of each kind are."""


def test_schema_kinds_are_the_config_kinds():
    assert [k.value for k in SchemaKind if k is not SchemaKind.all] == list(SCHEMA_KINDS)


@pytest.mark.parametrize("kind", SCHEMA_KINDS)
def test_printed_schema_validates_every_shipped_file_of_its_kind(kind):
    printed = invoke("schema", kind)
    assert printed.exit_code == 0, printed.output
    schema = json.loads(printed.stdout)
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    paths = sorted((ROOT / "configs" / SHIPPED[kind]).glob("*.toml"))
    assert paths
    for path in paths:
        errors = [e.message for e in validator.iter_errors(tomllib.loads(path.read_text()))]
        assert not errors, (path, errors)


def test_schema_refuses_an_unknown_key_as_the_loader_does():
    schema = json.loads(invoke("schema", "gains").stdout)
    document = tomllib.loads((ROOT / "configs" / "gains" / "paper-balanced.toml").read_text())
    document["surge"]["kq"] = 1.0
    with pytest.raises(jsonschema.ValidationError, match="kq"):
        jsonschema.validate(document, schema)


def test_all_schemas_into_a_folder_and_never_over_a_file(tmp_path):
    assert invoke("schema", "all").exit_code == 2  # one file each: --out needed
    written = invoke("schema", "all", "--out", tmp_path / "s")
    assert written.exit_code == 0, written.output
    names = sorted(p.name for p in (tmp_path / "s").iterdir())
    assert names == sorted(f"{k}.schema.json" for k in SCHEMA_KINDS)
    (tmp_path / "s" / "case.schema.json").write_text("mine")
    again = invoke("schema", "case", "--out", tmp_path / "s")
    assert again.exit_code == 2 and "exists" in again.output
    assert (tmp_path / "s" / "case.schema.json").read_text() == "mine"
    a_file = tmp_path / "s" / "case.schema.json"
    refused = invoke("schema", "gains", "--out", a_file)  # a file where the folder should be
    assert refused.exit_code == 2 and "not a folder" in refused.output


def test_init_copies_the_shipped_configs_and_replaces_nothing(tmp_path):
    done = invoke("init", tmp_path / "study", "--quiet")
    assert done.exit_code == 0, done.output
    copied = sorted(p.relative_to(tmp_path / "study") for p in (tmp_path / "study").rglob("*")
                    if p.is_file())
    assert copied == shipped_files()
    for name in copied:
        assert (tmp_path / "study" / name).read_bytes() == (ROOT / "configs" / name).read_bytes()
    assert detect_kind(tmp_path / "study" / "cases" / "1-30-0.1-fx-lv1.toml") == "case"
    mine = tmp_path / "study" / "gains" / "balanced.toml"
    mine.write_text("# edited\n")
    again = invoke("init", tmp_path / "study")
    assert again.exit_code == 2 and "nothing copied" in again.output
    assert mine.read_text() == "# edited\n"


@pytest.mark.parametrize("in_the_way", ["file for a folder", "link to nowhere"])
def test_init_copies_nothing_when_anything_is_in_the_way(tmp_path, in_the_way):
    """A file where a folder of the configs goes, or a link (even to nowhere) where a file
    goes, is found before any copy: nothing is copied, exit 2, one line naming it."""
    study = tmp_path / "study"
    if in_the_way == "file for a folder":
        study.mkdir()
        (study / "vehicles").write_text("notes\n")
        named = study / "vehicles"
    else:
        (study / "gains").mkdir(parents=True)
        (study / "gains" / "balanced.toml").symlink_to(tmp_path / "nowhere")
        named = study / "gains" / "balanced.toml"
    before = sorted(study.rglob("*"))
    refused = invoke("init", study)
    assert refused.exit_code == 2, refused.output
    assert str(named) in refused.output and "nothing copied" in refused.output
    assert sorted(study.rglob("*")) == before


def test_init_under_a_file_is_one_line(tmp_path):
    (tmp_path / "f").write_text("")
    refused = invoke("init", tmp_path / "f" / "sub")
    assert refused.exit_code == 2 and "f: exists and is not a folder" in refused.output
    assert "Errno" not in refused.output


def test_init_stopped_midway_takes_back_what_it_copied(tmp_path, monkeypatch):
    import shutil

    from bluerov_cli import shipped

    copied, copy = [], shutil.copyfileobj

    def disk_full_at_the_fifth(source, target):
        if len(copied) == 4:
            raise OSError(28, "No space left on device")
        copied.append(target)
        copy(source, target)

    monkeypatch.setattr(shipped.shutil, "copyfileobj", disk_full_at_the_fifth)
    (tmp_path / "study").mkdir()
    (tmp_path / "study" / "mine.txt").write_text("mine\n")
    refused = invoke("init", tmp_path / "study")
    assert refused.exit_code == 2 and "No space left" in refused.output
    assert len(copied) == 4
    assert [p.name for p in (tmp_path / "study").rglob("*")] == ["mine.txt"]


def test_schema_and_export_refuse_an_out_they_cannot_write_before_writing(tmp_path):
    """A folder where the file goes, a file where the folder goes: exit 2, one line naming
    the file, nothing written (no temporary file named)."""
    gains = ROOT / "configs" / "gains" / "paper-balanced.toml"
    (tmp_path / "s" / "case.schema.json").mkdir(parents=True)
    (tmp_path / "e" / "paper-balanced-1-30-0.1-fx-lv1.json").mkdir(parents=True)
    (tmp_path / "a-file").write_text("mine\n")
    for command, named in (
            (("schema", "case", "--out", tmp_path / "s", "--force"), "case.schema.json"),
            (("export", gains, "--to", "json", "--out", tmp_path / "e", "--force"),
             "paper-balanced-1-30-0.1-fx-lv1.json: is a folder"),
            (("export", gains, "--to", "json", "--out", tmp_path / "a-file"),
             "a-file is not a folder")):
        refused = invoke(*command)
        assert refused.exit_code == 2, refused.output
        assert named in refused.output and ".tmp" not in refused.output
    assert (tmp_path / "a-file").read_text() == "mine\n"
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == [tmp_path / "a-file"]
