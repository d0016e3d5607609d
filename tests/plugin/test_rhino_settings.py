"""Where the Rhino side finds the core's interpreter."""

import pytest

from bimadapt_rhino import settings as S


@pytest.fixture
def settings_file(tmp_path, monkeypatch):
    path = tmp_path / "conf" / "rhino.json"
    monkeypatch.setenv(S.ENV_SETTINGS, str(path))
    monkeypatch.delenv(S.ENV_PYTHON, raising=False)
    return path


def test_an_explicit_python_wins_over_the_environment_and_the_settings(settings_file, monkeypatch):
    S.save_settings({"python": "/from/settings"})
    monkeypatch.setenv(S.ENV_PYTHON, "/from/env")
    assert S.core_python("/explicit") == "/explicit"
    assert S.core_python() == "/from/env"
    monkeypatch.delenv(S.ENV_PYTHON)
    assert S.core_python() == "/from/settings"


def test_no_setting_leaves_the_search_to_the_client(settings_file):
    assert S.load_settings() == {} and S.core_python() is None


def test_saving_settings_creates_the_folder_and_round_trips(settings_file):
    assert S.save_settings({"python": "C:\\bimadapt\\.venv\\Scripts\\python.exe"}) == str(settings_file)
    assert S.load_settings() == {"python": "C:\\bimadapt\\.venv\\Scripts\\python.exe"}


def test_rejecting_a_settings_file_that_is_not_a_json_object(settings_file):
    settings_file.parent.mkdir(parents=True)
    settings_file.write_text("[1, 2]")
    with pytest.raises(ValueError, match="rhino.json: expected a JSON object"):
        S.load_settings()
    settings_file.write_text("{oops")
    with pytest.raises(ValueError, match="rhino.json: not valid JSON"):
        S.load_settings()
