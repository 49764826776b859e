"""The layout of the media folder, the one place that spells it: the worker writes there, the server serves it.

The database stores media-relative POSIX paths (checkpoints, clips), so a data folder can move; ``Path``s are
for reading and writing the files themselves.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

PUBLIC = re.compile(r"experiments/\d+/(clips/[0-9a-f]+|reference(_upload)?)\.webm")
"""Media-relative paths an annotator may fetch without the researcher token: query clips and the reference clip.
Everything else (the run folder's configs, logs, archive and checkpoints, the clip key) tells the answer key."""
CLIP_SIZE = (480, 270)
"""Width and height of the clips the worker renders: the label page shows two side by side."""


class ExperimentMedia:
    """One experiment's files: the loop's run directory with its archive, the query clips and the reference."""

    def __init__(self, root: Path, experiment_id: int) -> None:
        self.root = root
        """The media folder."""
        self.experiment_id = experiment_id
        self.folder = root / "experiments" / str(experiment_id)
        self.run_dir = self.folder / "run"
        """The loop's own run directory; a resumed worker continues from its files."""
        self.policies_dir = self.run_dir / "policies"
        """The loop's policy archive: checkpoints and trajectory banks by policy key."""
        self.reference_checkpoint = self.folder / "reference.pt"
        self.reference_bank = self.folder / "reference.npz"
        """The reference policy's rollout, beside its checkpoint like an archive bank."""
        self.reference_clip = self.folder / "reference.webm"
        self.reference_upload = self.folder / "reference_upload.webm"
        """A reference clip the researcher uploaded instead of the trained one."""
        self.study_dir = self.folder / "study"
        """A study experiment's report and figure, as last fitted from its labels (``trainer.study.stored``)."""

    def checkpoint(self, key: str) -> Path:
        return self.policies_dir / f"{key}.pt"

    def clip(self, policy: str, episode: int) -> Path:
        """The clip of one archived episode, as a query shows it, under a name that says nothing: a keyed hash
        of the policy and episode, so an annotator cannot tell from a URL which side is the new policy, and a
        resumed worker finds the clips it rendered before."""
        digest = hmac.new(self._clip_key, f"{policy}/{episode}".encode(), hashlib.sha256).hexdigest()[:32]
        return self.folder / "clips" / f"{digest}.webm"

    def batch(self, iteration: int) -> str:
        """An opaque name of an iteration's batch of queries, for the label page to tell batches apart (its undo
        ends with the batch) without learning how far the run is."""
        return hmac.new(self._clip_key, f"batch/{iteration}".encode(), hashlib.sha256).hexdigest()[:16]

    @cached_property
    def _clip_key(self) -> bytes:
        """The experiment's secret for clip names, made once and read once per instance (never served: see
        ``PUBLIC``)."""
        path = self.folder / "clip.key"
        if not path.exists():
            self.folder.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"clip.key.{os.getpid()}.tmp")
            tmp.write_bytes(os.urandom(32))
            try:
                os.link(tmp, path)  # atomic: a second process that raced here keeps the first key
            except FileExistsError:
                pass
            finally:
                tmp.unlink()
        return path.read_bytes()

    def relative(self, path: Path) -> str:
        """What the database stores for one of these files."""
        return path.relative_to(self.root).as_posix()


@dataclass(frozen=True)
class MediaLayout:
    """The media folder as a whole: experiments' files, and stored relative paths turned back into files."""

    root: Path

    def experiment(self, experiment_id: int) -> ExperimentMedia:
        return ExperimentMedia(self.root, experiment_id)

    def path(self, relative: str) -> Path:
        """The file a stored media-relative path names."""
        return self.root / relative

    def served(self, relative: str) -> Path | None:
        """The file a request's relative path names, or None when it is not a file inside the folder (no ``..``
        or link leads out of it)."""
        root = self.root.resolve()
        target = (root / relative).resolve()
        return target if target.is_relative_to(root) and target.is_file() else None
