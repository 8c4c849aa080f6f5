"""The table helper: Markdown and plain text from headers, rows and a format per column."""

from crane_bringup.tables import markdown, plain


def test_markdown_formats_numbers_by_column_and_escapes_cells():
    table = markdown(('name', 'J', 'met'), [('a|b', 0.0322964, True), ('c\nd', 2, False)],
                     ('', '.4f', '.4f'))
    assert table.splitlines() == ['| name | J | met |', '| --- | --- | --- |',
                                  '| a\\|b | 0.0323 | True |', '| c d | 2.0000 | False |']


def test_plain_aligns_columns_and_leaves_text_as_it_is():
    table = plain(('key', 'value'), [('energy_J', 2.64087), ('x', 'never')], ('', '.3f'))
    assert table.splitlines() == ['  key       value',
                                  '  energy_J  2.641',
                                  '  x         never']


def test_plain_without_headers_left_aligned_strips_trailing_spaces():
    assert plain(None, [('a', 1.5), ('long_key', 'x')], ('', '.6g'), align='<<') == \
        '  a         1.5\n  long_key  x'
