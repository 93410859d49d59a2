"""``paad-data validate --health``: the health findings of every shard of a dataset, and
a CI gate that fails when any passes its ``fail`` threshold."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.errors import DatasetError, HealthGateError
from paad_data.health.report import failing, finding_text, summary_line
from paad_data.store import layout
from paad_data.store.index import complete_shards


@dataclass
class HealthGate:
    """Per shard its summary line and its failing findings; shards measured before
    health existed (or with it off) are listed apart."""

    dataset: Path
    summaries: dict[str, str] = field(default_factory=dict)
    failures: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    unmeasured: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not any(self.failures.values())

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "summaries": self.summaries, "failures": self.failures,
                "unmeasured": self.unmeasured}


def health_gate(dataset: Path) -> HealthGate:
    """Read every complete shard's ``health`` attribute: the severities stored there,
    judged at extraction with that config's thresholds (a rerun of ``extract`` with other
    ``[health]`` settings measures the shard again; ``paad_data.extraction.plan``)."""
    gate = HealthGate(dataset)
    for shard in complete_shards(dataset):
        try:
            health = layout.shard_attrs(dataset, shard).get(names.ATTR_HEALTH)
        except DatasetError:
            continue  # validate reports the shard itself
        if not health:
            gate.unmeasured.append(shard)
            continue
        gate.summaries[shard] = summary_line(health)
        found = failing(health)
        if found:
            gate.failures[shard] = found
    return gate


def require_healthy(gate: HealthGate) -> None:
    """Raise HealthGateError naming the first failing finding unless none fails."""
    if gate.ok:
        return
    n = sum(len(v) for v in gate.failures.values())
    shard, found = next((s, f) for s, f in gate.failures.items() if f)
    raise HealthGateError(
        f"{gate.dataset}: {n} health finding(s) past their fail threshold in "
        f"{len(gate.failures)} shard(s); first: {shard}: {finding_text(found[0])}; see "
        "docs/health.md (the verdicts are those stored at extraction, with the thresholds "
        "of its config's [health] table: change them and run extract again, which "
        "re-measures the shards whose [health] settings changed)")
