"""What every resource of a show is: closed by `close()` (idempotent), and a context
manager, so the show harness holds them all in one ExitStack (closed in reverse order on a
refusal, an error or the end)."""

from __future__ import annotations

from typing import Any


class Closing:
    def close(self) -> None:  # pragma: no cover - each resource says how
        raise NotImplementedError

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
