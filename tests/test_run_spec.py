"""The run spec: what the orchestrator hands the process that holds a run's recording, written
once and read once (``scenarios.backends.host.RunSpec``)."""
from __future__ import annotations

import json
import socket

import pytest

from graph_common.schema import SchemaError
from scenarios.backends import orchestrator
from scenarios.backends.host import RunSpec
from scenarios.config import SCENARIO_DIR, Resolved, load_scenario, resolve


@pytest.mark.parametrize("name, measured", [("normal", False), ("sensor_noise", True)])
def test_the_spec_of_a_run_says_what_its_host_needs_and_reads_back_the_same(tmp_path, name,
                                                                            measured):
    r = resolve(load_scenario(SCENARIO_DIR / f"{name}.yaml"), duration_s=0.5)
    law = r.controllers[0]
    with socket.socket() as live:
        live.bind(("127.0.0.1", 0))
        port = live.getsockname()[1]
        work, mcap, files, path = orchestrator._prepare(r, law, tmp_path, "composed", 2.0, live)
        spec = RunSpec.read(path)
        assert spec == RunSpec(law, str(mcap), r.samples, measured, spec.metadata, port,
                               live.fileno(), 2.0)
    assert spec.metadata["scenario"] == r.only(law).record()
    assert Resolved.from_record(spec.metadata["scenario"]).only(law).record() == \
        spec.metadata["scenario"]                   # the in-process host's scenario, whole
    assert set(spec.metadata) == {"scenario", "versions", "code"}
    assert sorted(p.name for p in work.iterdir()) == sorted([path.name, *(
        f.name for f in files.values())])           # no second copy of the run's inputs


@pytest.mark.parametrize("change, field", [
    ({"samples": "many"}, "samples"), ({"measured": 1}, "measured"), ({"live": 1.5}, "live"),
    ({"rtf": None}, "rtf"), ({"metadata": []}, "metadata"), ({"extra": 1}, "extra"),
])
def test_a_spec_that_is_not_one_is_refused_naming_the_field(tmp_path, change, field):
    good = RunSpec("ppc", str(tmp_path / "ppc.mcap"), 10, False, {"versions": {}})
    assert RunSpec.read(good.write(tmp_path / "run.json")) == good
    doc = {**json.loads((tmp_path / "run.json").read_text()), **change}
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(SchemaError, match=rf"bad\.json\.{field}: "):
        RunSpec.read(tmp_path / "bad.json")
    del doc[field]
    if field in ("samples", "measured"):             # required
        (tmp_path / "bad.json").write_text(json.dumps(doc))
        with pytest.raises(SchemaError, match=rf"{field}: required key is missing"):
            RunSpec.read(tmp_path / "bad.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(SchemaError, match="not a run spec"):
        RunSpec.read(tmp_path / "bad.json")
