"""The Debian/Ubuntu packages the full test suite needs (the README's set-up names them in one
line, .ci/run installs them), and the one-line skip of a test whose package is missing: a test
never fails for a missing system package outside CI (in CI, where .ci/run installs them, it does)."""
import importlib
import os

import pytest

# package -> what needs it
PACKAGES = {
    "gcc": "the compiled kernel, the loader, the native FMU, the C hosts of the tests",
    "libtbb12": "ecospy's native library (the Ecos importer tests)",
    "gcc-mingw-w64-x86-64": "the native FMU's win64 binary",
    "wine64": "running the win64 binary in the tests",
    "gcc-aarch64-linux-gnu": "the native FMU's aarch64-linux binary",
    "libc6-dev-arm64-cross": "the aarch64 C library (linking, qemu-user)",
    "qemu-user": "running the aarch64-linux binary in the tests",
    "clang": "the second target compiler of the native FMU's strict source build",
}
INSTALL = "sudo apt-get install " + " ".join(PACKAGES)


def missing(package):
    """The one line a test skips with when `package` is missing."""
    return f"needs the Debian/Ubuntu package {package} ({PACKAGES[package]}): sudo apt-get install {package}"


def skip_or_fail(package, error=None):
    reason = missing(package) + (f" ({error})" if error else "")
    if os.environ.get("CI"):
        pytest.fail(f"CI must have it (.ci/run installs it): {reason}")
    pytest.skip(reason)


def import_ecospy(module="ecospy"):
    """ecospy (or one of its modules): skips with one line when its native library (libtbb12)
    cannot be loaded, which raises OSError, not ImportError."""
    try:
        return importlib.import_module(module)
    except OSError as e:
        skip_or_fail("libtbb12", str(e).split(":")[0])
    except ImportError as e:
        pytest.skip(f"needs the pip package ecospy (pip install -e \".[test]\"): {e}")
