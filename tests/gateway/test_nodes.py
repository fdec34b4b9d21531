"""The node layout table: consistent with the controller interface and with the README."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import MISSING
from pathlib import Path

import pytest

from controller.interface import Command, Measurement, Phase, Status, StepFlag
from gateway import nodes as N


def _names(group: str) -> list[str]:
    return [n.name for n in N.NODES if n.group == group]


def test_node_ids_unique_and_grouped() -> None:
    ids = [n.node_id for n in N.NODES]
    assert len(ids) == len(set(ids))
    assert {n.group for n in N.NODES} == set(N.GROUPS)
    assert all(n.node_id == f"{n.group}.{n.name}" for n in N.NODES)


def test_only_measurements_are_client_writable() -> None:
    assert {n.group for n in N.NODES if n.writable} == {N.MEASUREMENT}
    assert all(n.writable for n in N.NODES if n.group == N.MEASUREMENT)


#: The deck scan's point arrays (`controller.measurement.MAX_SCAN_POINTS` each at most).
ARRAYS = ("scan_y_m", "scan_z_m")


def test_measurement_nodes_are_the_measurement_fields_plus_mode_and_sequence() -> None:
    from controller.measurement import MAX_SCAN_POINTS

    fields = [f.name for f in dataclasses.fields(Measurement)]
    assert sorted(_names(N.MEASUREMENT)) == sorted([*fields, "observe_only", "sequence"])
    assert sorted(N.MEASUREMENT_WRITE_ORDER) == sorted(_names(N.MEASUREMENT))
    assert N.MEASUREMENT_WRITE_ORDER[-2:] == ("observe_only", "sequence")
    assert all(N.node(N.MEASUREMENT, f).data_type == "Double" for f in fields)
    mode = N.node(N.MEASUREMENT, "observe_only")
    assert (mode.data_type, mode.initial) == ("Boolean", False)  # stepping unless set
    assert [n.name for n in N.NODES if n.is_array] == list(ARRAYS)
    assert all(N.node(N.MEASUREMENT, f).max_length == MAX_SCAN_POINTS for f in ARRAYS)
    assert N.LAYOUT_VERSION == 5


def test_command_nodes_cover_every_command_field() -> None:
    # The plan arrays (compare=False) are for plotting in process, not PLC nodes.
    fields = [f.name for f in dataclasses.fields(Command) if f.compare]
    assert sorted(_names(N.COMMAND)) == sorted([*fields, "sequence"])


def test_integer_types_hold_the_enums() -> None:
    # Command.flags is UInt64: every StepFlag bit must fit; phase/status fit Int32.
    assert max(int(f) for f in StepFlag) < 2**64
    assert N.node(N.COMMAND, "flags").data_type == "UInt64"
    assert max(int(p) for p in Phase) < 2**31 and max(int(s) for s in Status) < 2**31
    assert N.node(N.COMMAND, "status").initial == int(Status.STALE_MEASUREMENT)


def test_units_are_in_the_names() -> None:
    suffix = {
        "m": "_m",
        "s": "_s",
        "m/s": "_m_s",
        "N": "_n",
        "rad": "_rad",
        "kg": "_kg",
        "m/s^2": "_m_s2",
        "rad/s": "_rad_s",
    }
    for n in N.NODES:
        if n.unit:
            assert n.name.endswith(suffix[n.unit]), n.node_id


def test_bad_spec_raises() -> None:
    with pytest.raises(ValueError, match="data_type"):
        N.NodeSpec(N.COMMAND, "x", "Float", "", False, 0.0, "")
    with pytest.raises(ValueError, match="unit"):
        N.NodeSpec(N.COMMAND, "x", "Double", "furlong", False, 0.0, "")
    with pytest.raises(ValueError, match="max_length"):
        N.NodeSpec(N.COMMAND, "x", "Double", "", False, 0.0, "", -1)


def test_readme_documents_the_layout() -> None:
    readme = Path(N.__file__).with_name("README.md").read_text(encoding="utf-8")
    assert N.readme_table() in readme, "regenerate the table: python -m gateway.nodes"
    assert N.NAMESPACE_URI in readme


def _readme() -> str:
    return Path(N.__file__).with_name("README.md").read_text(encoding="utf-8")


def test_readme_handshake_lists_every_measurement_field() -> None:
    readme = _readme()
    step1 = readme[readme.index("1. The PLC writes") : readme.index("2. The server")]
    written = re.findall(r"`(?:Measurement\.)?(\w+)`", step1)
    assert written == list(N.MEASUREMENT_WRITE_ORDER)
    optional = [f.name for f in dataclasses.fields(Measurement) if f.default is not MISSING]
    listed = re.search(r"((?:`\w+`(?:, |\s+and\s+))*`\w+`)\s+are optional", readme)
    assert re.findall(r"`(\w+)`", listed[1]) == optional


def test_readme_lists_every_status_and_unit_code() -> None:
    readme = " ".join(_readme().split())
    statuses = ", ".join(f"{int(s)} {s.name}" for s in Status)
    assert f"`Command.status`: {statuses}." in readme
    codes = ", ".join(dict.fromkeys(code for code, _ in N.UNECE_UNITS.values()))
    assert sorted(codes.split(", ")) == sorted(
        re.search(r"UNECE code: ([\w, ]+)\)", readme)[1].split(", ")
    )
