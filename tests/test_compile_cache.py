"""Where the compiled code is cached: the user's cache folder, never the package."""

from pathlib import Path

import pytest

pytest.importorskip("numba")

import amplifier  # noqa: E402
from amplifier import compiled  # noqa: E402

PACKAGE = Path(amplifier.__file__).resolve().parent


@pytest.fixture
def no_numba_cache_dir(monkeypatch):
    from numba.core import config

    monkeypatch.setattr(config, "CACHE_DIR", "")


def test_the_cache_is_in_the_users_cache_folder(no_numba_cache_dir, monkeypatch, tmp_path):
    monkeypatch.setattr("sys.platform", "linux")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    folder = compiled.cache_dir()
    assert folder == tmp_path / "xdg" / "amplifier" / "numba" and folder.is_dir()
    assert not folder.resolve().is_relative_to(PACKAGE)


def test_a_relative_xdg_cache_home_is_ignored(no_numba_cache_dir, monkeypatch, tmp_path):
    """The XDG base-directory rule: a relative path is invalid and ignored."""
    monkeypatch.setattr("sys.platform", "linux")
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert compiled.cache_dir() == tmp_path / ".cache" / "amplifier" / "numba"


def test_an_unwritable_home_falls_back_to_a_private_temporary_folder(
        no_numba_cache_dir, monkeypatch, tmp_path):
    monkeypatch.setattr("sys.platform", "linux")
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocked))
    monkeypatch.setenv("HOME", str(blocked))
    monkeypatch.setattr("tempfile.gettempdir", lambda: str(tmp_path / "tmp"))
    folder = compiled.cache_dir()
    assert folder.is_relative_to(tmp_path / "tmp") and folder.is_dir()


def test_numba_cache_dir_wins(monkeypatch, tmp_path):
    from numba.core import config

    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path))
    assert compiled.cache_dir() == tmp_path / "amplifier"
