"""One settings object for server and worker, from ``DAPPER_*`` environment variables (or a ``.env`` file)."""

from __future__ import annotations

from pathlib import Path

from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="DAPPER_", env_file=".env", extra="ignore")

    data_dir: Path = Path("data")
    """Where the default SQLite file, the media folder and the generated API token live."""
    database_url: str | None = None
    """Any SQLAlchemy URL; default: SQLite at ``data_dir/dapper.db``. PostgreSQL works unchanged."""
    media_dir: Path | None = None
    """Clips, checkpoints and plots; default ``data_dir/media``."""
    api_token: str | None = None
    """Bearer token of the researcher endpoints; generated into ``data_dir/api_token`` on first start if unset."""
    lease_seconds: float = 300.0
    """How long a query stays leased to an annotator who opened it without answering."""
    worker_threads: int | None = None
    """Physics threads of each of this host's worker processes (``nthread``); default every core. Several workers
    on one host share its cores: give each its part."""
    host: str = "127.0.0.1"
    port: int = 8000

    @property
    def url(self) -> str:
        return self.database_url or f"sqlite:///{(self.data_dir / 'dapper.db').as_posix()}"

    @property
    def media(self) -> Path:
        return self.media_dir or self.data_dir / "media"
