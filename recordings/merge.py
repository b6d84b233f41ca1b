"""``rths merge IN ... --out OUT``: recordings of one run joined into one.

When it makes sense: the inputs are of the *same run* (same run id and config hash), e.g. two
recorders of one test (one in each lab: each may have lost what the other has) or slices of
it (``rths slice``). Two different tests are never merged (their steps would interleave into
a run that never happened; compare them with ``rths diff``): that is an error.

The merged file holds every distinct message once: a message is identified by (topic, type,
sequence, wire bytes); the same one in several inputs is kept from the first input that has it
(its log time: the receive time of that recorder). The same (topic, type, step) with different
bytes in two inputs means they are not recordings of one run: an error. Metadata and
attachments are the first input's (an attachment only a later input has is added); the
``receipt`` keeps the master's sent counts and gets the merged file's written counts per
topic, so ``rths info`` says *completed* once the inputs together hold everything the master
sent. A ``merge`` record names the inputs and the counts. A slice's replay prefix is kept only
when the merged state does not start at step 1 (then the prefix of the input that starts
first); ``slice`` metadata is dropped (the merge record names the inputs).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from recordings.mcap_reader import (
    LoggedMessage,
    read_attachments,
    read_messages,
    read_metadata,
    read_schemas,
)
from recordings.native import require_native
from recordings.rewrite import write_recording
from recordings.slice import PREFIX_ATTACHMENT, SLICE_METADATA
from recordings.streams import stream_of

__all__ = ["MERGE_METADATA", "MergeError", "MergeReport", "merge_recordings"]

MERGE_METADATA = "merge"


class MergeError(ValueError):
    """Inputs that cannot be merged (not one run, conflicting messages)."""


@dataclass(frozen=True)
class MergeReport:
    run_id: str
    messages: int  # written
    duplicates: int  # messages found in more than one input (kept once)
    filled: int  # messages only a later input had (what the first one lacked)


def _identity(path: Path) -> tuple[str, str]:
    meta = read_metadata(path)
    return meta.get("run", {}).get("run_id", ""), meta.get("config", {}).get("hash", "")


_MANY_PER_STEP = ("Hello", "Control", "Invalid", "Quality", "LinkStats")


def merge_recordings(inputs: list[Path], out: Path, force: bool = False) -> MergeReport:
    """Merge ``inputs`` (recordings of one run) into ``out``; see the module docstring."""
    inputs = [Path(p) for p in inputs]
    out = Path(out)
    if len(inputs) < 2:
        raise MergeError("merge needs at least two recordings of one run")
    if any(out.exists() and out.resolve() == p.resolve() for p in inputs):
        raise MergeError(f"{out}: is an input; refusing to write over it")
    if out.exists() and not force:
        raise FileExistsError(f"{out}: exists; refusing to overwrite it (use --force)")
    for p in inputs:
        require_native(p, "merge")
    ids = [_identity(p) for p in inputs]
    if len(set(ids)) != 1:
        listed = "; ".join(f"{p}: run {r or '?'} (config {h[:12] or '?'})"
                           for p, (r, h) in zip(inputs, ids, strict=True))
        raise MergeError(f"not recordings of one run ({listed}); merge joins the recordings of "
                         f"one test (two recorders, slices); compare tests with rths diff")
    seen: dict[tuple[str, str, int, bytes], int] = {}
    by_step: dict[tuple[str, str, int], bytes] = {}
    kept: list[LoggedMessage] = []
    dups = filled = 0
    first_state: dict[int, int] = {}  # input -> its first State step
    for i, p in enumerate(inputs):
        for m in read_messages(p):
            if m.msg_type == "State":
                first_state[i] = min(first_state.get(i, m.sequence), m.sequence)
            key = (m.topic, m.msg_type, m.sequence, m.payload)
            if key in seen:
                dups += 1
                continue
            step = (m.topic, m.msg_type, m.sequence)
            # one step may hold several Quality / LinkStats (one per site), Hellos, Controls
            if m.msg_type not in _MANY_PER_STEP and step in by_step:
                raise MergeError(f"{p}: {stream_of(m.topic)[1]} step {m.sequence} differs from "
                                 f"{inputs[seen[(*step, by_step[step])]]}'s: not recordings of "
                                 f"one run")
            seen[key] = i
            by_step[step] = m.payload
            kept.append(m)
            filled += i > 0
    kept.sort(key=lambda m: m.log_time_ns)  # stable: each input's order within a time
    meta = read_metadata(inputs[0])
    schemas: dict[str, str] = {}
    attachments: dict = {}
    for p in inputs:
        for t, text in read_schemas(p).items():
            schemas.setdefault(t, text)
        for name, a in read_attachments(p).items():
            attachments.setdefault(name, a)
    starts = {i: s for i, s in first_state.items()}
    attachments.pop(PREFIX_ATTACHMENT, None)
    if starts and min(starts.values()) > 1:
        earliest = min(starts, key=starts.get)
        prefix = read_attachments(inputs[earliest]).get(PREFIX_ATTACHMENT)
        if prefix is not None:
            attachments[PREFIX_ATTACHMENT] = prefix
    receipt = next((read_metadata(p)["receipt"] for p in inputs if "receipt" in
                    read_metadata(p)), None)
    metadata = {name: data for name, data in meta.items()
                if name not in (SLICE_METADATA, "receipt", MERGE_METADATA)}
    if receipt is not None:
        written: dict[str, int] = {}
        for m in kept:
            rel = stream_of(m.topic)[1]
            written[rel] = written.get(rel, 0) + 1
        sent = json.loads(receipt.get("sent") or "{}")
        missing = {t: n - written.get(t, 0) for t, n in sent.items() if n > written.get(t, 0)}
        metadata["receipt"] = {**receipt, "written": json.dumps(written, sort_keys=True),
                               "missing": json.dumps(missing, sort_keys=True)}
    metadata[MERGE_METADATA] = {"inputs": json.dumps([str(p) for p in inputs]),
                                "messages": str(len(kept)), "duplicates": str(dups),
                                "filled": str(filled)}
    write_recording(out, schemas, metadata, attachments.values(), kept)
    return MergeReport(ids[0][0], len(kept), dups, filled)
