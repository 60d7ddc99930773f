"""The README's tables of parameters, topics and messages match the code, so they cannot drift."""

from __future__ import annotations

import re

from conftest import MSG_DIR, REPO_ROOT

from muc_ros.core.params import ENCODER_PARAMS, FUSION_PARAMS, markdown_table

README = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
NODE_SOURCES = {
    "encoder_node": (REPO_ROOT / "muc_ros" / "ros" / "encoder_node.py").read_text(encoding="utf-8"),
    "fusion_node": (REPO_ROOT / "muc_ros" / "ros" / "fusion_node.py").read_text(encoding="utf-8"),
}


def _table_after(heading: str) -> list:
    """Rows (lists of cells) of the first Markdown table after `heading`."""
    start = README.index(heading)
    rows = []
    for line in README[start:].splitlines()[1:]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            break
    return rows[2:]


def test_parameter_tables_are_generated_from_the_specs():
    for specs in (ENCODER_PARAMS, FUSION_PARAMS):
        assert markdown_table(specs) in README, (
            "README parameter table is out of date: regenerate with `python -m muc_ros.core.params`")


def test_topic_table_matches_the_nodes():
    rows = _table_after("### Topics")
    assert any(row[1].startswith("`<view_topics>`") for row in rows), "the fusion node's inputs are undocumented"
    documented = {(row[0], row[1].strip("`")) for row in rows if not row[1].startswith("`<")}
    in_code = set()
    for node, source in NODE_SOURCES.items():
        for topic in re.findall(r"create_(?:publisher|subscription)\(\s*\w+,\s*f?\"([^\"]+)\"", source):
            in_code.add((node, re.sub(r"\{\w+\}", "<id>", topic)))  # f"/humans/bodies/{body_id}/..." -> <id>
    assert documented == in_code, f"README only: {documented - in_code}; code only: {in_code - documented}"


def test_message_table_lists_every_message():
    documented = {row[0].strip("`") for row in _table_after("## Messages")}
    assert documented == {p.stem for p in MSG_DIR.glob("*.msg")}
