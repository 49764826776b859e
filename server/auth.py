"""The researcher's bearer token: from settings, or generated once and kept in the data folder."""

from __future__ import annotations

import secrets

from trainer.store.settings import Settings


def ensure_token(settings: Settings) -> tuple[str, bool]:
    """(token, generated now). A generated token is written to ``data_dir/api_token`` (mode 600) and reused."""
    if settings.api_token:
        return settings.api_token, False
    path = settings.data_dir / "api_token"
    if path.exists():
        return path.read_text().strip(), False
    path.parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(24)
    path.write_text(token + "\n")
    path.chmod(0o600)
    return token, True
