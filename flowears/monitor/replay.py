"""``flowears monitor OUT``: the page over a finished run folder, from its ``tracks.jsonl``, ``potentials.jsonl``,
``run.json`` and per-source WAV folders."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from flowears.outputs import RUN_FILE
from flowears.yamlpos import parse_scalar

WAV_NAME = re.compile(r"source_(\d+)\.wav")


class ReplayError(ValueError):
    """A folder that holds no run the monitor can show; the message says what is missing."""


def _unit(row: dict) -> list[float]:
    return [row["x"], row["y"], row["z"]]


class RunFolder:
    """A finished (or interrupted) run folder, read once.

    Parameters
    ----------
    folder : path
        A folder ``flowears run`` wrote (``run.json`` and at least one JSON-lines file of tracks or
        potentials).

    Raises
    ------
    ReplayError
        No ``run.json``, or nothing to show.
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        record = self.folder / RUN_FILE
        if not record.is_file():
            hint = " (it is not a folder)" if not self.folder.is_dir() else ""
            raise ReplayError(f"{self.folder}: no {RUN_FILE}{hint}; give the output folder of a flowears run "
                              f"(-o of flowears run, default out/<graph name>)")
        try:
            self.record = json.loads(record.read_text())
        except (OSError, ValueError) as exc:
            raise ReplayError(f"{record}: cannot read it: {exc}") from None
        self.tracks: dict[int, list] = {}
        self.potentials: dict[int, list] = {}
        self.times: dict[int, float] = {}
        for path in sorted(self.folder.glob("*.jsonl")):
            self._read_lines(path)
        if not self.tracks and not self.potentials:
            raise ReplayError(f"{self.folder}: no tracks or potentials (.jsonl with 'sources' or 'potentials' "
                              f"per line) to show")
        self.audio = self._audio_dirs()

    def _read_lines(self, path: Path) -> None:
        with path.open() as fh:
            for number, line in enumerate(fh, 1):
                if not line.strip():
                    continue
                try:
                    obj = json.loads(line)
                except ValueError:
                    if number == 1:
                        return  # not a JSON-lines file of a run
                    break       # an interrupted run's last line may be cut: keep what is whole
                if not isinstance(obj, dict) or "frame" not in obj:
                    return
                f = int(obj["frame"])
                self.times.setdefault(f, float(obj.get("t", 0.0)))
                if "sources" in obj and f not in self.tracks:
                    self.tracks[f] = [[s["id"], *_unit(s), s.get("activity", 1.0)] for s in obj["sources"]]
                elif "potentials" in obj and f not in self.potentials:
                    self.potentials[f] = [[*_unit(p), p.get("energy", 0.0), p.get("probability", 0.0)]
                                          for p in obj["potentials"]]

    def _audio_dirs(self) -> dict[str, list[int]]:
        out = {}
        for sub in sorted(p for p in self.folder.iterdir() if p.is_dir()):
            ids = sorted(int(m.group(1)) for p in sub.iterdir() if (m := WAV_NAME.fullmatch(p.name)))
            if ids:
                out[sub.name] = ids
        return out

    # ------------------------------------------------------------------ what the server asks
    def info(self) -> dict[str, Any]:
        r = self.record
        rate, hop = r.get("sample_rate"), r.get("hop") or 1
        return {"mode": "replay", "graph": r.get("graph", ""), "input": r.get("input", ""), "sample_rate": rate,
                "hop": hop, "frame_rate": rate / hop if rate else None, "array": r.get("array"),
                "audio": list(self.audio), "audio_sources": self.audio, "tracks": bool(self.tracks),
                "potentials": bool(self.potentials), "tunables": [], "tuning": r.get("tuning", []),
                "status": r.get("status"), "duration": r.get("duration"), "wall_seconds": r.get("wall_seconds"),
                "real_time_factor": r.get("real_time_factor"), "folder": str(self.folder)}

    def frames(self) -> list[list]:
        """Every frame as the live page gets them: ``[frame, t, tracks, potentials]``."""
        return [[f, round(self.times[f], 4), self.tracks.get(f, []), self.potentials.get(f, [])]
                for f in sorted(self.times)]

    def overlay_sets(self) -> dict[str, Any]:
        """The run's ``--set`` values and its tuning's last values, as an overlay holds them."""
        # run.json keeps the command line's values as text: read them back as --set does
        sets: dict[str, Any] = {k: parse_scalar(v) if isinstance(v, str) else v
                                for k, v in self.record.get("sets", {}).items()}
        for entry in self.record.get("tuning", []):
            sets[f"{entry['block']}.{entry['param']}"] = entry["value"]
        return sets

    def audio_file(self, stream: str, name: str) -> Path | None:
        """The WAV ``name`` of the folder ``stream``, if it is one of the run's per-source files."""
        if stream not in self.audio or not WAV_NAME.fullmatch(name):
            return None
        path = self.folder / stream / name
        return path if path.is_file() else None
