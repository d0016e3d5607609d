"""Where the core's interpreter is: the one setting the Rhino side needs.

The core runs in its own venv (``make setup``: ``.venv/bin/python`` of the bimadapt checkout, Python
3.11). Order: an explicit path (a component's ``python`` input), else the environment variable
``BIMADAPT_PYTHON``, else the settings file ``~/.bimadapt/rhino.json`` ({"python": PATH}; its location
can be moved with ``BIMADAPT_RHINO_SETTINGS``), else None: the client then looks for ``bimadapt``'s
python on PATH.

Example::

    from bimadapt_rhino.settings import core_python, save_settings
    save_settings({"python": r"C:\\bimadapt\\.venv\\Scripts\\python.exe"})
    core_python()
"""

from __future__ import annotations

import json
import os

ENV_PYTHON = "BIMADAPT_PYTHON"
ENV_SETTINGS = "BIMADAPT_RHINO_SETTINGS"


def settings_path():
    """Path of the settings file (str)."""
    return os.environ.get(ENV_SETTINGS) or os.path.join(os.path.expanduser("~"), ".bimadapt", "rhino.json")


def load_settings(path=None):
    """The settings dict ({} when there is no file). A file that is not a JSON object raises ValueError
    naming it."""
    p = path or settings_path()
    if not os.path.isfile(p):
        return {}
    with open(p, encoding="utf-8") as f:
        try:
            data = json.load(f)
        except ValueError as exc:
            raise ValueError("%s: not valid JSON (%s)" % (p, exc)) from None
    if not isinstance(data, dict):
        raise ValueError("%s: expected a JSON object such as {\"python\": PATH}" % p)
    return data


def save_settings(settings, path=None):
    """Write ``settings`` (a dict) to the settings file, creating its folder; returns the path."""
    if not isinstance(settings, dict):
        raise ValueError("settings: expected a dict, got %s" % type(settings).__name__)
    p = path or settings_path()
    folder = os.path.dirname(p)
    if folder:
        os.makedirs(folder, exist_ok=True)
    tmp = p + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(settings, f, indent=1)
    os.replace(tmp, p)
    return p


def core_python(explicit=None, path=None):
    """The core's interpreter: ``explicit``, else $BIMADAPT_PYTHON, else the settings' "python", else
    None (the client searches PATH)."""
    if explicit:
        return str(explicit)
    if os.environ.get(ENV_PYTHON):
        return os.environ[ENV_PYTHON]
    return load_settings(path).get("python") or None
