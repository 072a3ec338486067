"""contact_sheet refuses pictures it cannot show (review: they were drawn wrong, silently)."""

import numpy as np
import pytest

from pixmig_cl.checks import ParameterError
from pixmig_cl.compare import contact_sheet


@pytest.mark.parametrize("picture, needle", [
    (np.zeros((8, 8, 5)), "1-4 channels"),                  # lost channels 4 and 5
    (np.zeros((3, 8, 8)), "1-4 channels"),                  # channels first: 3 rows of 8 channels
    (np.where(np.eye(8) > 0, np.nan, 0.5), "NaN"),          # drew noise
    (np.full((8, 8), 200, np.int32), "unsupported"),        # saturated to white
    (np.zeros(8), "shape"),                                 # IndexError
    (np.zeros((1, 8, 8, 3)), "shape"),                      # Pillow's TypeError
])
def test_contact_sheet_refuses_pictures_it_cannot_show(picture, needle):
    with pytest.raises(ValueError, match=needle) as error:
        contact_sheet([np.zeros((8, 8)), picture], ["good", "bad"])
    assert "pictures[1]" in str(error.value) and "\n" not in str(error.value)


def test_contact_sheet_refuses_bad_labels_and_font_sizes():
    picture = np.zeros((8, 8), np.uint8)
    with pytest.raises(ParameterError, match="labels must be strings"):
        contact_sheet([picture], [3])
    with pytest.raises(ParameterError, match="font_size must be a whole number >= 1"):
        contact_sheet([picture], ["a"], font_size=0)
    with pytest.raises(ParameterError, match=r"pass \[picture\]"):
        contact_sheet(picture, ["a"] * 8)


def test_contact_sheet_still_takes_every_supported_picture():
    pictures = [np.zeros((6, 7), bool), np.zeros((6, 7, 2), np.uint16), np.ones((6, 7, 4)),
                np.zeros((6, 7, 3), ">f4"), np.zeros((6, 7, 1), np.float16)]
    sheet = contact_sheet(pictures, list("abcde"))
    assert sheet.dtype == np.uint8 and sheet.ndim == 3


def test_compare_sheet_names_the_keyword_meant():
    from pixmig_cl.compare import compare_sheet

    with pytest.raises(ParameterError, match=r"method \(did you mean methods\?\)"):
        compare_sheet(np.zeros((8, 8), np.uint8), 2, method="nearest")
