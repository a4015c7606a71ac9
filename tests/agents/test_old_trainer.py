"""The old trainer's reference (tests/agents/old_trainer.py): recomputed from the commit's tree on a
machine it has no record of, and equal to the record where it has one."""

import pytest

from tests.agents import old_trainer


@pytest.mark.integration
def test_an_unrecorded_machine_recomputes_the_reference_from_the_old_commit(monkeypatch):
    here = old_trainer.RECORDED.get(old_trainer.machine_key() or "", {}).get("legacy-one-module")
    monkeypatch.setattr(old_trainer, "machine_key", lambda: "a machine never seen")
    monkeypatch.setattr(old_trainer, "_COMPUTED", {})
    ref = old_trainer.reference("legacy-one-module")
    assert len(ref.digests) == 1 and len(ref.digests[0]) == 64
    assert len(ref.evals) == 3 and all(len(e) == 2 for e in ref.evals) and len(ref.finals) == 2
    if here is not None:  # where this machine is recorded, the record is what the commit gives here
        assert old_trainer.Reference.of(here) == ref


def test_the_machine_key_names_jaxlib_and_the_cpu():
    key = old_trainer.machine_key()
    assert key is None or (key.startswith("jaxlib ") and " simd " in key)
