"""Outputs never replace inputs: every command that writes refuses an output that is, contains or lies
inside one of its inputs (through links and bag directories too), with or without --force, and
--force replaces only a bag."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest
import yaml
from test_bag_io import _write_sample

from muc_ros.bag.outputs import OutputOverlapError, check_output, check_replaceable
from muc_ros.cli.main import main


def _digest(path: Path) -> str:
    """sha256 over every file under path (names and bytes)."""
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(path.parent)).encode() + f.read_bytes())
    return h.hexdigest()


@pytest.fixture
def bags(tmp_path):
    """A single-file bag and a bag directory, each with a few messages."""
    _write_sample(tmp_path / "in.mcap", n=3)
    _write_sample(tmp_path / "dir_bag", n=3)
    return tmp_path / "in.mcap", tmp_path / "dir_bag"


def test_check_output_relations(tmp_path, bags):
    single, directory = bags
    (tmp_path / "link.mcap").symlink_to(single)
    (tmp_path / "alias").symlink_to(tmp_path)
    refused = {
        single: "is", tmp_path / "link.mcap": "is", tmp_path / "alias" / "in.mcap": "is",
        tmp_path / "sub" / ".." / "in.mcap": "is",
        tmp_path: "contains", tmp_path.parent: "contains",
        directory / "dir_bag.mcap": "is inside", directory / "new.mcap": "is inside", directory: "is",
    }
    for out, relation in refused.items():
        with pytest.raises(OutputOverlapError, match=f"{relation} the input"):
            check_output(out, [single, directory])
    check_output(tmp_path / "fused.mcap", [single, directory, None])
    check_output(tmp_path / "other_dir", [single, directory])


def test_a_link_to_a_bag_directory_counts_as_the_bag(tmp_path, bags):
    _, directory = bags
    (tmp_path / "dir_link").symlink_to(directory)
    with pytest.raises(OutputOverlapError, match="is inside the input"):
        check_output(tmp_path / "dir_link" / "x.mcap", [directory])
    with pytest.raises(OutputOverlapError, match="is the input"):
        check_output(directory, [tmp_path / "dir_link"])


def test_force_replaces_only_a_bag(tmp_path, bags):
    single, directory = bags
    check_replaceable(single)
    check_replaceable(directory)
    check_replaceable(tmp_path / "absent")
    (tmp_path / "work").mkdir()
    (tmp_path / "work" / "notes.txt").write_text("mine")
    (tmp_path / "report.pdf").write_text("mine")
    (tmp_path / "link.mcap").symlink_to(single)
    for out, match in ((tmp_path / "work", "holds other things \\(notes.txt\\)"), (tmp_path / "report.pdf", "not this file"),
                       (tmp_path / "link.mcap", "not a link")):
        with pytest.raises(OutputOverlapError, match=match):
            check_replaceable(out)


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_replay_refuses_its_input_as_output(tmp_path, bags, capsys, force):
    single, directory = bags
    before = {p: _digest(p) for p in (single, directory)}
    (tmp_path / "link.mcap").symlink_to(single)
    for bag, out in ((single, single), (single, tmp_path / "link.mcap"), (directory, directory),
                     (directory, directory / "fused.mcap"), (directory / "dir_bag.mcap", directory),
                     (single, tmp_path)):
        assert main(["replay", str(bag), "--out", str(out), "--quiet", *force]) == 2
        err = capsys.readouterr().err
        assert "outputs never replace or write into inputs" in err and str(bag) in err
    assert {p: _digest(p) for p in (single, directory)} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir_bag", "in.mcap", "link.mcap"]


def test_sim_and_record_force_never_delete_a_directory_that_is_no_bag(tmp_path, capsys):
    work = tmp_path / "work"
    work.mkdir()
    (work / "code.py").write_text("print('mine')\n")
    assert main(["sim", "--out", str(work), "--force", "--quiet", "--seconds", "0.1"]) == 2
    assert "--force replaces only a bag" in capsys.readouterr().err
    assert main(["bag", "record", "-a", "-o", str(work), "--force", "--quiet"]) == 2
    assert "--force replaces only a bag" in capsys.readouterr().err
    assert (work / "code.py").read_text() == "print('mine')\n"


def test_train_refuses_an_output_folder_around_its_inputs(tmp_path, bags, capsys):
    single, _ = bags
    config = tmp_path / "train.yaml"
    config.write_text(yaml.safe_dump({"output": str(tmp_path), "data": {"source": "bags", "train_bags": [str(single)]}}))
    before = _digest(single)
    assert main(["train", "--config", str(config), "--quiet"]) == 2
    assert "output folder" in capsys.readouterr().err
    assert main(["train", "--config", str(config), "--quiet", "--output", str(single)]) == 2
    assert f"is the input {single}" in capsys.readouterr().err
    assert _digest(single) == before and not (tmp_path / "last.pt").exists()


def test_eval_refuses_an_output_folder_that_holds_its_checkpoint_or_bags(tmp_path, bags, capsys):
    single, directory = bags
    checkpoint = tmp_path / "models" / "fusion.pt"
    checkpoint.parent.mkdir()
    checkpoint.write_bytes(b"not read: refused first")
    for argv in (["--checkpoint", str(checkpoint), "--out", str(checkpoint.parent)],
                 ["--bags", str(directory), "--out", str(directory / "results")]):
        assert main(["eval", *argv, "--quiet"]) == 2
        assert "outputs never replace or write into inputs" in capsys.readouterr().err
    assert sorted(os.listdir(checkpoint.parent)) == ["fusion.pt"] and not (directory / "results").exists()


def test_replay_into_a_directory_it_cannot_write_says_so(tmp_path, bags, capsys, monkeypatch):
    """Read-only directories: refused before the work (os.access), or when creating the file fails
    (root ignores permissions, a read-only file system does not)."""
    single, _ = bags
    (tmp_path / "ro").mkdir()
    monkeypatch.setattr(os, "access", lambda path, mode: Path(path) != tmp_path / "ro")
    assert main(["replay", str(single), "--out", str(tmp_path / "ro" / "x.mcap"), "-p", "fusion_mode:=average",
                 "--quiet"]) == 1
    assert f"cannot write into {tmp_path / 'ro'}: permission denied" in capsys.readouterr().err
    monkeypatch.undo()

    def read_only(self, *args, **kwargs):
        raise OSError(30, "Read-only file system", str(self))

    monkeypatch.setattr(Path, "mkdir", read_only)
    assert main(["replay", str(single), "--out", str(tmp_path / "ro" / "x.mcap"), "-p", "fusion_mode:=average",
                 "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "cannot write into" in err and "Read-only file system" in err and "Traceback" not in err
    assert os.listdir(tmp_path / "ro") == []
