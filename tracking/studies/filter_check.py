"""What a study asks of its filter, checked once before any run (:func:`check_study_filter`).

A study calls ``update(..., mask=...)`` when some steps use part of the observations — a fusion (one member
invalid while the other is valid), AoA1 (its bearing windows and displacement observations are valid at different
steps) or injected dropouts — and ``update(..., offset=...)`` when AoA1 in a matched study knows the previous-state
offset F⁻¹ u_k (:mod:`tracking.studies.vehicle_setup`). :func:`tracking.filters.probe.probe_filter` refuses a filter
without those keywords, or without any other part of the protocol, before the first run starts.
"""

from __future__ import annotations

from tracking.filters.probe import probe_filter
from tracking.methods.registry import method_specs


def mask_reason(config) -> str:
    """Why ``config``'s runs update with part of the observations (``""``: they do not)."""
    specs = method_specs(config.method)
    reasons = []
    if len(specs) > 1:
        reasons.append(f"the fusion {config.method}")
    reasons += [f"method {s.name}" for s in specs if s.previous_instant and len(specs) == 1]
    if config.dropout > 0:
        reasons.append(f"dropout = {config.dropout:g} (injected dropouts)")
    return " and ".join(reasons)


def offset_reason(config) -> str:
    """Why ``config``'s runs pass a previous-state offset to ``update`` (``""``: they do not)."""
    prev = [s.name for s in method_specs(config.method) if s.previous_instant]
    if prev and config.truth == "matched" and config.matched_input and config.aoa1_lag == 1:
        return f"method {prev[0]} in a matched study (truth='matched')"
    return ""


def check_study_filter(config) -> None:
    """Probe ``config.filter`` for what ``config`` needs (module docstring); a FilterProtocolError if it cannot."""
    probe_filter(config.filter, needs_mask=mask_reason(config), needs_offset=offset_reason(config),
                 config=config.filter_config())
