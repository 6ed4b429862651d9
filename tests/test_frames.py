import pytest

from dentfair_usd.frames import format_frames, parse_frames, samples_for_frames


@pytest.mark.parametrize(
    "text, expected",
    [
        ("1001-1005", [1001, 1002, 1003, 1004, 1005]),
        ("1001-1009x2", [1001, 1003, 1005, 1007, 1009]),
        ("1001-1010x3", [1001, 1004, 1007, 1010]),
        ("1001,1005,1010-1012", [1001, 1005, 1010, 1011, 1012]),
        ("1005, 1001 ,1003", [1001, 1003, 1005]),
        ("7", [7]),
        ("1-3,2-4", [1, 2, 3, 4]),
        ("-3--1", [-3, -2, -1]),
        ("1001.5", [1001.5]),
        ("0-1x0.5", [0, 0.5, 1]),
    ],
)
def test_parse(text, expected):
    assert parse_frames(text) == [float(x) for x in expected]


@pytest.mark.parametrize("text", ["", " ", "a-b", "1001-", "1001-1100x", "1001-1100x0",
                                  "1100-1001", "1,,2", "1001-1100y2", "1x2"])
def test_parse_errors(text):
    with pytest.raises(ValueError):
        parse_frames(text)


def test_parse_rejects_huge_lists():
    with pytest.raises(ValueError, match="more than"):
        parse_frames("1-100000000")


@pytest.mark.parametrize("frames", [[1001, 1002, 1003], [1, 3, 5, 7], [1, 2, 10, 11, 12, 20],
                                    [5], [1, 4], [-2, -1, 0, 1],
                                    [1001 + 0.25 * k for k in range(16)],
                                    [1001.125, 1001.25, 1007.5], [1001.1, 1001.2, 1001.3]])
def test_format_round_trip(frames):
    text = format_frames(frames)
    assert parse_frames(text) == [float(f) for f in frames]


def test_format_compresses():
    assert format_frames([1001, 1002, 1003, 1004]) == "1001-1004"
    assert format_frames([1, 3, 5, 7]) == "1-7x2"
    assert format_frames([1, 5]) == "1,5"
    # A motion-blurred cache's samples: one item, not one per sample.
    assert format_frames([1001 + 0.25 * k for k in range(16)]) == "1001-1004.75x0.25"
    assert format_frames([1001.125, 1001.1]) == "1001.1,1001.125"  # not 1001.12


def test_whole_frames_take_their_sub_frame_samples():
    samples = [1000.75, 1001, 1001.25, 1001.5, 1001.75, 1002, 1002.25, 1003]
    # Each frame owns [F - 0.5, F + 0.5): 1001.5 belongs to 1002.
    assert samples_for_frames(samples, [1001]) == [1000.75, 1001, 1001.25]
    assert samples_for_frames(samples, [1002]) == [1001.5, 1001.75, 1002, 1002.25]
    # Chunks of whole frames take every sample exactly once between them.
    first, second = samples_for_frames(samples, [1001]), samples_for_frames(samples, [1002, 1003])
    assert sorted(first + second) == samples and not set(first) & set(second)
    assert samples_for_frames(samples, parse_frames("1001-1003x2")) == [1000.75, 1001, 1001.25,
                                                                         1003]
    assert samples_for_frames(samples, [1005]) == []
    assert samples_for_frames([], [1001]) == []


def test_fractional_time_codes_take_only_their_own_sample():
    samples = [1001.0, 1001.1, 1001.2, 1001.3, 1001.5]
    assert samples_for_frames(samples, [1001.25]) == []
    assert samples_for_frames(samples, [1001.5]) == [1001.5]
    # A stepped range's codes carry rounding (1001 + 3 * 0.1 != 1001.3) and still match.
    codes = parse_frames("1001.1-1001.3x0.1")
    assert samples_for_frames(samples, codes) == [1001.1, 1001.2, 1001.3]
