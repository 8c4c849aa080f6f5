"""Tables as Markdown or plain text, from headers and rows, numbers by a format per column.

One place for the layout of every table a command prints or writes: the caller says what
each column holds and how its numbers are shown, not how the lines are padded.
"""

from typing import Any, Sequence


def cell(value: Any, spec: str = '') -> str:
    """Return ``value`` as shown: a number (not a bool) in ``spec``, anything else as str."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and spec:
        return format(value, spec)
    return str(value)


def cells(rows: Sequence[Sequence[Any]], formats: Sequence[str] | None) -> list[list[str]]:
    return [[cell(value, formats[n] if formats else '') for n, value in enumerate(row)]
            for row in rows]


def markdown(headers: Sequence[str], rows: Sequence[Sequence[Any]],
             formats: Sequence[str] | None = None) -> str:
    """Return a Markdown table; a '|' or a line break in a cell is escaped."""
    def line(values: Sequence[str]) -> str:
        return '| ' + ' | '.join(v.replace('|', '\\|').replace('\n', ' ') for v in values) + ' |'
    return '\n'.join([line(headers), '| ' + ' | '.join('---' for _ in headers) + ' |',
                      *(line(row) for row in cells(rows, formats))])


def plain(headers: Sequence[str] | None, rows: Sequence[Sequence[Any]],
          formats: Sequence[str] | None = None, align: str | None = None,
          indent: str = '  ') -> str:
    """Return a plain-text table, columns two spaces apart, without a header when None.

    ``align`` has a '<' or '>' per column (default: the first left, the others right).
    """
    shown = cells(rows, formats)
    lines = [list(headers)] if headers is not None else []
    lines += shown
    columns = max(len(line) for line in lines) if lines else 0
    align = align or '<' + '>' * (columns - 1)
    widths = [max(len(line[n]) for line in lines if n < len(line)) for n in range(columns)]
    return '\n'.join(
        (indent + '  '.join(f'{value:{align[n]}{widths[n]}}' for n, value in enumerate(line)))
        .rstrip() for line in lines)
