"""The README's variable table is generated from the parameter table, not written by hand."""
from pathlib import Path

from vehicle4wd.parameters import VARIABLES, markdown_table

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_variable_table_matches_parameter_table():
    text = README.read_text()
    table = text.split("<!-- variables:begin -->\n")[1].split("\n<!-- variables:end -->")[0]
    assert table == markdown_table(VARIABLES)
