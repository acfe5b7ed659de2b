"""Plain-text and Markdown tables for the command-line tools."""

from __future__ import annotations


class Table:
    def __init__(self, title: str, columns: list[str]) -> None:
        self.title = title
        self.columns = columns
        self.rows: list[list[str]] = []

    def add(self, row: list[str]) -> None:
        if len(row) != len(self.columns):
            raise ValueError(f"expected {len(self.columns)} cells, found {len(row)}")
        self.rows.append([str(cell) for cell in row])

    def text(self) -> str:
        widths = [max(len(c), *(len(r[i]) for r in self.rows)) if self.rows else len(c)
                  for i, c in enumerate(self.columns)]
        line = lambda cells: "  ".join(cell.rjust(w) for cell, w in zip(cells, widths))  # noqa: E731
        rule = "-" * len(line(self.columns))
        body = "\n".join(line(r) for r in self.rows)
        return f"{self.title}\n{rule}\n{line(self.columns)}\n{rule}\n{body}\n"

    def markdown(self) -> str:
        head = "| " + " | ".join(self.columns) + " |"
        rule = "|" + "|".join("---" for _ in self.columns) + "|"
        body = "\n".join("| " + " | ".join(r) + " |" for r in self.rows)
        return f"**{self.title}**\n\n{head}\n{rule}\n{body}\n"
