"""The README's variable table is generated from the parameter table, not written by hand."""
from pathlib import Path

from vehicle4wd.parameters import VARIABLES, markdown_table

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_variable_table_matches_parameter_table():
    text = README.read_text()
    table = text.split("<!-- variables:begin -->\n")[1].split("\n<!-- variables:end -->")[0]
    assert table == markdown_table(VARIABLES)


def test_committed_model_data_header_is_generated_from_the_table():
    """kernel.c and the native FMU take their indices from model_data.h: it must be the one
    build_fmu.py generates from parameters.py (run `python build_fmu.py` after changing the table)."""
    import build_fmu

    assert build_fmu.MODEL_DATA_HEADER.read_text() == build_fmu.model_data_header()
