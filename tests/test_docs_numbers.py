"""The pages' numbers come from the commands (test_harness/docs.py, `python -m test_harness docs`):
every generated part of the pages names a generator and every generator has its part; the fast
generators (docs.FAST) run here and the pages agree with them within the stated tolerance (one
unit of the last printed digit; a measured time within a factor docs.TIME_FACTOR); the slow ones
(real-time HIL runs, the full sweep) are run by `python -m test_harness docs` before a release."""
import pytest

from test_harness import docs


def test_every_part_has_its_generator_and_every_generator_its_part():
    found = docs.regions()
    assert set(found) == set(docs.GENERATORS), (sorted(found), sorted(docs.GENERATORS))
    assert set(docs.FAST) <= set(docs.GENERATORS)


@pytest.mark.parametrize("name", docs.FAST)
def test_page_agrees_with_its_generator(name, tmp_path):
    page, body = docs.regions()[name]
    problems = docs.disagreements(body, docs.GENERATORS[name](tmp_path))
    assert not problems, f"{page.name} [{name}]: {problems}; run python -m test_harness docs {name}"


def test_the_tolerance():
    """One unit of the last printed digit for a computed number, a factor for a time (~)."""
    assert docs.disagreements("16.40 km/h, 1553 rpm", "16.41 km/h, 1552 rpm") == []
    assert docs.disagreements("16.40 km/h", "16.42 km/h") == ["16.40 against 16.42"]
    assert docs.disagreements("−1.00 cm", "-1.00 cm") == []
    assert docs.disagreements("took ~10 s", "took ~28 s") == []
    assert docs.disagreements("took ~10 s", "took ~31 s") == ["~10 against ~31 (time, factor 3)"]
    assert docs.disagreements("1 and 2", "1") == ["2 numbers in the page, 1 generated"]
