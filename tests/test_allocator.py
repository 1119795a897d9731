import sys

import pytest

import dualdeblur
from dualdeblur.allocator import tune_allocator


def test_tune_allocator_applies_on_glibc_and_is_a_no_op_elsewhere():
    applied = tune_allocator()
    if sys.platform.startswith("linux"):
        import platform

        if platform.libc_ver()[0] == "glibc":
            assert applied is True
    else:
        assert applied is False
    # a threshold of 0 is valid (glibc: every block from mmap) and can be set back
    assert tune_allocator(mmap_threshold_mib=0) == applied
    assert tune_allocator() == applied


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mmap_threshold_mib=-1), r"mmap_threshold_mib must be an integer in \[0, 2047\] MiB"),
        (dict(trim_threshold_mib=4096), r"trim_threshold_mib must be an integer in \[0, 2047\]"),
        (dict(top_pad_mib=1.5), r"top_pad_mib must be an integer in \[0, 2047\] MiB, got 1.5"),
    ],
)
def test_tune_allocator_rejects_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        tune_allocator(**kwargs)


def test_the_python_api_is_at_the_top_level():
    from dualdeblur import pipeline

    assert dualdeblur.deblur is pipeline.deblur
    assert dualdeblur.Settings is pipeline.Settings and dualdeblur.Result is pipeline.Result
