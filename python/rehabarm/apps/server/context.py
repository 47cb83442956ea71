"""What the dashboard's routes share: the store, the live hub, the session manager, the
protocols and the caches of workspaces and reports."""

from __future__ import annotations

import json
import logging
import tempfile
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fastapi import HTTPException

from rehabarm import __version__
from rehabarm.apps.server import messages as m
from rehabarm.apps.server.display import DisplayHub
from rehabarm.apps.server.live import LiveHub
from rehabarm.apps.server.sessions import SessionManager
from rehabarm.errors import ConfigError, InputError
from rehabarm.model.bench import Setup
from rehabarm.model.subject import SIDES, Side, Subject
from rehabarm.model.workspace import Workspace, build_workspaces
from rehabarm.session.protocol import (
    PAPER_TARGETS_MM,
    ProtocolSource,
    builtin_protocols,
    read_protocol,
)
from rehabarm.store import Store, StoredSubject

__all__ = ["Context", "load_protocols"]

log = logging.getLogger("rehabarm.server")
_DASHBOARD_KEYS = ("height_mm", "affected_side", "fm_ue", "rom")


def load_protocols(directory: Path | None) -> dict[str, ProtocolSource]:
    """The builtin protocols and the ``*.toml`` of `directory`, by name; ConfigError for a bad
    file or a name given twice."""
    found: dict[str, ProtocolSource] = {}
    sources = [read_protocol(name) for name in builtin_protocols()]
    if directory is not None:
        if not Path(directory).is_dir():
            raise ConfigError(str(directory), "", None, "--protocols: expected a directory")
        sources += [read_protocol(p) for p in sorted(Path(directory).glob("*.toml"))]
    for source in sources:
        name = source.protocol.name
        if name in found:
            raise ConfigError(
                source.source, "name", name, f"a protocol {name!r} is also in {found[name].source}"
            )
        found[name] = source
    return found


class Context:
    """The server's state (one per app)."""

    def __init__(
        self,
        store: Store,
        db_url: str,
        device: str,
        protocols: dict[str, ProtocolSource],
        setup: Setup | None = None,
        workspace_samples: int = 1_000_000,
        display_hz: float | None = None,
    ) -> None:
        self.store = store
        self.device = device
        self.protocols = protocols
        self.setup = setup or Setup()
        self.workspace_samples = workspace_samples
        self.hub = LiveHub(__version__, device)
        self.display = DisplayHub(self.setup, self.hub, self._latest, display_hz)
        self.manager = SessionManager(db_url, self.hub, self.setup, self.display)
        self._spaces: dict[str, dict[str, Workspace]] = {}
        self._spaces_lock = threading.Lock()
        self._reports = tempfile.TemporaryDirectory(prefix="rehabarm-reports-")
        self._report_lock = threading.Lock()

    # -- subjects ---------------------------------------------------------------------------
    def stored_subject(self, subject_id: int) -> StoredSubject:
        try:
            return self.store.subject(subject_id)
        except InputError as exc:
            raise HTTPException(404, str(exc)) from None

    @staticmethod
    def subject_config(body: m.SubjectIn, keep: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The stored document of a subject: the entered fields, beside what the dashboard
        does not edit (measured segment lengths from a subject file); checked as a Subject."""
        if body.affected_side == "none" and body.fm_ue != 66.0:
            raise HTTPException(
                422,
                f"fm_ue = {body.fm_ue:g} with affected_side 'none': give the affected side, or "
                "66 (healthy)",
            )
        config = {k: v for k, v in (keep or {}).items() if k not in _DASHBOARD_KEYS}
        config.update(height_mm=body.height_mm, affected_side=body.affected_side, fm_ue=body.fm_ue)
        if body.rom is not None:
            config["rom"] = body.rom
        subject_model(config)  # ConfigError (422) naming the field
        return config

    @staticmethod
    def subject_view(stored: StoredSubject) -> m.Subject:
        c = stored.config
        rom = c.get("rom")
        return m.Subject(
            id=stored.id,
            pseudonym=stored.pseudonym,
            height_mm=c["height_mm"],
            affected_side=c.get("affected_side", "none"),
            fm_ue=c.get("fm_ue", 66.0),
            rom=None if rom is None else {s: dict(v) for s, v in rom.items()},
        )

    def workspaces(self, stored: StoredSubject) -> dict[str, Workspace]:
        """The subject's workspaces, built once per config (and cached)."""
        subject = subject_model(stored.config)
        key = json.dumps([stored.id, subject.model_dump(mode="json")], sort_keys=True)
        with self._spaces_lock:
            if key not in self._spaces:
                self._spaces[key] = build_workspaces(
                    subject, self.setup, samples=self.workspace_samples, seed=0
                )
            return self._spaces[key]

    @staticmethod
    def targets_mm() -> dict[Side, list[list[float]]]:
        return {side: [list(p) for p in PAPER_TARGETS_MM[side]] for side in SIDES}

    # -- sessions ---------------------------------------------------------------------------
    def _latest(self) -> Mapping[str, Any] | None:
        """The running session loop's latest tick (the display's frames)."""
        runner = self.manager.runner
        loop = runner.loop if runner is not None else None
        return loop.latest() if loop is not None else None

    def known_session(self, session_id: int) -> str | None:
        """Why the display cannot show session `session_id` (None: it runs)."""
        try:
            info = self.store.session(session_id)
        except InputError:
            return f"session {session_id} does not exist"
        if info.status != "running":
            return f"session {session_id} has ended ({info.status})"
        return None

    def session_info(self, session_id: int) -> Any:
        try:
            return self.store.session(session_id)
        except InputError as exc:
            raise HTTPException(404, str(exc)) from None

    def start_session(self, stored: StoredSubject, source: ProtocolSource, device: str) -> int:
        subject = subject_model(stored.config)
        c = stored.config
        return self.manager.start(
            subject_id=stored.id,
            pseudonym=stored.pseudonym,
            subject=subject,
            fm_ue=c.get("fm_ue", 66.0),
            source=source,
            device=device,
            workspaces=self.workspaces(stored),
        )

    def report(self, session_id: int) -> Path:
        """The folder of a session's report, written once (409 while the session runs)."""
        from rehabarm.report.html import write_report

        info = self.session_info(session_id)
        if info.status == "running":
            raise HTTPException(
                409, f"session {session_id} is running: its report comes at its end"
            )
        folder = Path(self._reports.name) / f"session-{session_id}"
        with self._report_lock:
            if not (folder / "index.html").is_file():
                write_report(
                    info,
                    self.store.rounds(session_id),
                    self.store.events(session_id),
                    self.store.samples(session_id),
                    folder,
                )
        return folder

    def shutdown(self) -> None:
        """Server shutdown: a running session is e-stopped and stopped, then the store closed."""
        if self.manager.running:
            for name in ("estop", "stop"):
                try:
                    self.manager.command(name)
                except Exception as exc:  # shutting down whatever the state
                    log.warning("shutdown: %s: %s", name, exc)
            self.manager.join(15.0)
        self.store.close()
        self._reports.cleanup()


def subject_model(config: Mapping[str, Any]) -> Subject:
    """The Subject of a stored document (``fm_ue`` is the virtual subject's, not the body's)."""
    return Subject.from_mapping({k: v for k, v in config.items() if k != "fm_ue"}, "subject")
