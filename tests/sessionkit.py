"""Helpers of the session tests: a protocol written to a file and read back."""

from __future__ import annotations

from pathlib import Path

from rehabarm.session.protocol import ProtocolSource, read_protocol


def write_protocol(tmp_path: Path, text: str, name: str = "protocol.toml") -> ProtocolSource:
    """`text` as `tmp_path / name`, read as a protocol file (its source kept)."""
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return read_protocol(path)
