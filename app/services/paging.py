"""One page of an admin listing: its rows and where it sits among the rest."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

RowT = TypeVar("RowT")


@dataclass(frozen=True)
class Page(Generic[RowT]):
    """Page ``page`` (1-based) of a listing of ``total`` rows, ``per_page`` to a page.

    Each listing documents its own order and filters where it builds the page.
    """

    rows: Sequence[RowT]
    total: int
    page: int
    per_page: int

    @property
    def n_pages(self) -> int:
        """How many pages the rows fill (at least one, so an empty listing has a page 1)."""
        return max(1, -(-self.total // self.per_page))
