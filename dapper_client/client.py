"""``DapperClient``: the researcher's REST API (``/api/v1``) from Python, typed and small.

Only httpx, pydantic and tqdm at import time (pandas only for ``labels``; all in ``pip install
'dapper-pbrl[client]'``), never ``server`` or ``trainer``, so the client runs against a platform elsewhere.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Self

import httpx
from tqdm.auto import tqdm

from dapper_client.models import Experiment, Iteration, Policy, Progress, Query

if TYPE_CHECKING:
    import pandas as pd

API = "/api/v1"
TIMESTAMP_COLUMNS = ("shown_at", "answered_at")
LABEL_COLUMNS = (
    "experiment_id",
    "query_id",
    "iteration",
    "policy_x",
    "episode_x",
    "policy_i",
    "episode_i",
    "left_is_x",
    "y",
    "choice",
    "annotator",
    *TIMESTAMP_COLUMNS,
    "response_ms",
)
"""The export's fields but the two feature dicts, which ``labels`` spreads into ``x_<feature>`` and ``i_<feature>``
columns like the CSV export; named here so that an experiment without labels still gets a frame with columns."""


class DapperError(Exception):
    """What went wrong, in the server's words: ``status`` is the HTTP status (None when no answer came: the
    server could not be reached, or the client gave up waiting) and ``detail`` the server's ``detail`` text."""

    def __init__(self, detail: str, status: int | None = None, url: str | None = None) -> None:
        self.detail = detail
        self.status = status
        self.url = url
        where = f" ({url})" if url else ""
        super().__init__(f"HTTP {status}: {detail}{where}" if status is not None else f"{detail}{where}")


class DapperClient:
    """A researcher's session with one dapper server.

    ``base_url`` is the server's root as ``dapper up`` prints it (``http://127.0.0.1:8000``); ``token`` is the
    researcher token, by default ``DAPPER_API_TOKEN`` from the environment. Use it as a context manager, or call
    ``close``, so that its connections are released.
    """

    def __init__(self, base_url: str, token: str | None = None, timeout: float = 30.0) -> None:
        token = token if token is not None else os.environ.get("DAPPER_API_TOKEN")
        self.base_url = base_url.rstrip("/")
        self.timeout = timeout
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(base_url=self.base_url, headers=headers, timeout=timeout)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    # --- experiments -------------------------------------------------------------------------------------------

    def create_experiment(self, **settings: Any) -> Experiment:
        """A new experiment (status ``created``; ``start`` it). ``settings`` are the fields of ``POST
        /api/v1/experiments`` (``name``, ``task``, ``annotator``, ``max_queries``, ...; the rest default): the
        server checks them, so a bad one raises ``DapperError`` 422 with the same words as the command line."""
        return Experiment.model_validate(self._json("POST", f"{API}/experiments", json=settings))

    def experiments(self) -> list[Experiment]:
        return [Experiment.model_validate(e) for e in self._json("GET", f"{API}/experiments")]

    def experiment(self, experiment_id: int) -> Experiment:
        return Experiment.model_validate(self._json("GET", f"{API}/experiments/{experiment_id}"))

    def start(self, experiment_id: int) -> Experiment:
        return self._control(experiment_id, "start")

    def pause(self, experiment_id: int) -> Experiment:
        return self._control(experiment_id, "pause")

    def resume(self, experiment_id: int) -> Experiment:
        """Resume a paused experiment, or retry a failed one."""
        return self._control(experiment_id, "resume")

    def stop(self, experiment_id: int) -> Experiment:
        return self._control(experiment_id, "stop")

    def _control(self, experiment_id: int, action: str) -> Experiment:
        return Experiment.model_validate(self._json("POST", f"{API}/experiments/{experiment_id}/{action}"))

    # --- what a run produced ----------------------------------------------------------------------------------

    def iterations(self, experiment_id: int) -> list[Iteration]:
        return [Iteration.model_validate(i) for i in self._json("GET", f"{API}/experiments/{experiment_id}/iterations")]

    def policies(self, experiment_id: int) -> list[Policy]:
        return [Policy.model_validate(p) for p in self._json("GET", f"{API}/experiments/{experiment_id}/policies")]

    def queries(self, experiment_id: int, status: str | None = None) -> list[Query]:
        """Every query, oldest first; ``status`` (pending, leased, labelled) keeps those in it."""
        params = {"status": status} if status is not None else None
        answer = self._json("GET", f"{API}/experiments/{experiment_id}/queries", params=params)
        return [Query.model_validate(q) for q in answer]

    def labels_records(self, experiment_id: int) -> list[dict[str, Any]]:
        """Every label, oldest first, as the export's JSON records (timestamps as ISO strings in UTC with ``Z``):
        for code without pandas, and for writing the records back out unchanged."""
        response = self._request("GET", f"{API}/experiments/{experiment_id}/export", params={"format": "jsonl"})
        return [json.loads(line) for line in response.text.splitlines() if line.strip()]

    def labels(self, experiment_id: int) -> pd.DataFrame:
        """Every label as a DataFrame, one row each: the export's fields, each side's features spread into
        ``x_<feature>`` and ``i_<feature>`` columns (as in the CSV export), ``shown_at`` and ``answered_at`` as
        UTC datetimes. Needs pandas (the ``client`` extra)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("DapperClient.labels needs pandas: pip install 'dapper-pbrl[client]'") from None
        rows = [_flat(record) for record in self.labels_records(experiment_id)]
        frame = pd.DataFrame(rows) if rows else pd.DataFrame(columns=list(LABEL_COLUMNS))
        for column in TIMESTAMP_COLUMNS:
            frame[column] = pd.to_datetime(frame[column], utc=True, format="ISO8601")
        return frame

    def export_policy(
        self, experiment_id: int, policy_id: int, path: str | Path, format: Literal["onnx", "torchscript"] = "onnx"
    ) -> Path:
        """Download a policy for deployment (``Policy.id`` from ``policies``) to ``path``, as ONNX or as its
        TorchScript file. The file appears whole or not at all: it is written beside and renamed at the end."""
        target = Path(path)
        partial = target.with_name(target.name + ".part")
        url = f"{API}/experiments/{experiment_id}/policies/{policy_id}/export"
        try:
            with self._stream("GET", url, params={"format": format}) as response, partial.open("wb") as out:
                for chunk in response.iter_bytes():
                    out.write(chunk)
        except BaseException:
            partial.unlink(missing_ok=True)
            raise
        partial.replace(target)
        return target

    # --- following a run --------------------------------------------------------------------------------------

    def follow(
        self, experiment_id: int, *, poll_s: float = 1.0, timeout: float | None = None, progress_bar: bool = False
    ) -> Iterator[Progress]:
        """Yield the experiment's progress whenever it changes, until it is finished, failed or stopped (the last
        progress yielded says which). ``progress_bar`` draws a tqdm bar of labels against ``max_queries``.

        Polls ``GET /experiments/{id}`` every ``poll_s`` rather than reading the ``/events`` stream: the stream's
        progress carries no label count, and the server itself checks for changes only once a second."""
        deadline = None if timeout is None else time.monotonic() + timeout
        bar = None
        last: Progress | None = None
        try:
            while True:
                now = Progress.of(self.experiment(experiment_id))
                if now != last:
                    if progress_bar:
                        bar = bar or tqdm(total=now.max_queries, desc=f"experiment {experiment_id}", unit="label")
                        bar.n = now.labels
                        bar.set_postfix_str(now.describe())
                    yield now
                    last = now
                if now.done:
                    return
                if deadline is not None and time.monotonic() > deadline:
                    raise DapperError(f"experiment {experiment_id} is still {now.status} after {timeout} s")
                time.sleep(poll_s)
        finally:
            if bar is not None:
                bar.close()

    def wait(
        self,
        experiment_id: int,
        until: str | Collection[str] = "finished",
        *,
        timeout: float | None = None,
        poll_s: float = 1.0,
        progress_bar: bool = False,
    ) -> Experiment:
        """Follow the experiment until its status is ``until`` (one status or several) and return it; raise
        ``DapperError`` if it ends otherwise (failed, with the worker's message) or ``timeout`` passes."""
        wanted = {until} if isinstance(until, str) else set(until)
        for now in self.follow(experiment_id, poll_s=poll_s, timeout=timeout, progress_bar=progress_bar):
            if now.status in wanted:
                return self.experiment(experiment_id)
        # follow ends only after yielding a terminal status, which was not one wanted.
        reason = f": {now.message}" if now.message else ""
        raise DapperError(f"experiment {experiment_id} ended {now.status}, not {' or '.join(sorted(wanted))}{reason}")

    # --- HTTP -------------------------------------------------------------------------------------------------

    def _json(self, method: str, path: str, **kwargs: Any) -> Any:
        return self._request(method, path, **kwargs).json()

    def _request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        with self._transport(path):
            response = self._http.request(method, path, **kwargs)
        _check(response)
        return response

    @contextmanager
    def _stream(self, method: str, path: str, **kwargs: Any) -> Iterator[httpx.Response]:
        """A response read piece by piece (large files), checked before its body is used."""
        with self._transport(path), self._http.stream(method, path, **kwargs) as response:
            if response.is_error:
                response.read()
            _check(response)
            yield response

    @contextmanager
    def _transport(self, path: str) -> Iterator[None]:
        """Network failures as ``DapperError`` naming the URL, instead of httpx's traceback."""
        url = f"{self.base_url}{path}"
        try:
            yield
        except httpx.TimeoutException:
            raise DapperError(f"no answer within {self.timeout} s", url=url) from None
        except httpx.TransportError as err:
            raise DapperError(f"could not reach {self.base_url}: {err or type(err).__name__}", url=url) from None


def _check(response: httpx.Response) -> None:
    """Raise the server's ``{"detail": ...}`` of a 4xx or 5xx answer as ``DapperError``."""
    if not response.is_error:
        return
    try:
        detail = response.json().get("detail", response.text)
    except (ValueError, AttributeError):
        detail = response.text or response.reason_phrase
    url = f"{response.request.method} {response.request.url}"
    raise DapperError(detail if isinstance(detail, str) else json.dumps(detail), response.status_code, url)


def _flat(record: dict[str, Any]) -> dict[str, Any]:
    """An export record as one row: the feature dicts spread into ``x_<feature>`` and ``i_<feature>``."""
    row = {key: value for key, value in record.items() if key not in ("features_x", "features_i")}
    for side in ("x", "i"):
        row.update({f"{side}_{name}": value for name, value in (record.get(f"features_{side}") or {}).items()})
    return row
