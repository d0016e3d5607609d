"""ifcopenshell.validate's EXPRESS rules, compiled once and cached on disk.

``ifcopenshell.validate(..., express_rules=True)`` runs the schema's WHERE and global rules, which
IfcOpenShell ships transpiled to Python (``ifcopenshell/express/rules/IFC4.py``, 0.6 MB). Every run
parses that source, rewrites its asserts with pytest's assertion rewriter and compiles it: about
4 s of CPU before a single rule runs, whatever the model's size (0.3 s parse, 3.3 s rewrite, 0.6 s
compile for IFC4, measured with ifcopenshell 0.9.0). The result is a code object that depends only
on that source and the Python version, so it is compiled once and kept (``marshal``) in the cache
folder, keyed by the ifcopenshell version, the schema, the Python version and the source's SHA-256;
``rules_cached`` makes the executor use it. The rules, their order and their messages are
IfcOpenShell's own: nothing is left out.

Cache folder: ``$BIMADAPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/bimadapt``, else ``~/.cache/bimadapt``
(subfolder ``express/``). A folder that cannot be written leaves the rules compiled in memory only.

Example::

    import ifcopenshell, ifcopenshell.validate as iv
    from bimadapt.model.express import rules_cached
    f = ifcopenshell.open("ifc_samples/specimen_butt_joint.ifc")
    log = iv.json_logger()
    with rules_cached(f.schema_identifier):
        iv.validate(f, log, express_rules=True)
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import marshal
import sys
import threading
from pathlib import Path

_MEMO: dict = {}  # cache key -> code object, within one process
_LOCK = threading.Lock()  # the executor's module is patched while it runs: one run at a time


def cache_dir() -> Path:
    """The folder the compiled rules are kept in (see the module docstring)."""
    from ..disk_cache import cache_dir as folder

    return folder("express")


def _rules_source(schema_identifier: str) -> Path:
    import ifcopenshell.express.rule_executor as rx

    return Path(rx.__file__).parent / "rules" / f"{schema_identifier}.py"


def compile_rules(schema_identifier: str, source: str):
    """The code object the executor would compile from ``source`` (its asserts rewritten by pytest's
    rewriter, as ifcopenshell.express.rule_executor.run does)."""
    from _pytest import assertion

    tree = ast.parse(source)
    assertion.rewrite.rewrite_asserts(mod=tree, source=source)
    return compile(tree, f"{schema_identifier}.py", "exec")


def rules_code(schema_identifier: str):
    """(code object, cache file or None) of the schema's rules: from memory, from the cache folder,
    or compiled and stored there. None when ifcopenshell ships no rules for the schema."""
    import ifcopenshell

    src_path = _rules_source(schema_identifier)
    if not src_path.is_file():
        return None, None
    source = src_path.read_text()
    digest = hashlib.sha256(source.encode("utf-8")).hexdigest()[:16]
    py = f"{sys.implementation.cache_tag}"
    name = f"{schema_identifier}-ifcopenshell{ifcopenshell.version}-{py}-{digest}.marshal"
    path = cache_dir() / name
    if name in _MEMO:
        return _MEMO[name], path
    code = None
    if path.is_file():
        try:
            code = marshal.loads(path.read_bytes())
        except (OSError, ValueError, EOFError, TypeError):
            code = None  # a damaged cache file: compiled again below
    if code is None:
        code = compile_rules(schema_identifier, source)
        from ..atomic import write_bytes
        from ..errors import OutputError

        try:
            write_bytes(path, marshal.dumps(code))
        except (OSError, OutputError):
            path = None  # not writable: kept in memory only
    _MEMO[name] = code
    return code, path


@contextlib.contextmanager
def rules_cached(schema_identifier: str):
    """Within the block, ifcopenshell's rule executor uses the cached code object of the schema's
    rules instead of compiling them (it still reads the source, for its messages). Without rules
    for the schema (the executor then compiles a .exp of its own) or an executor of another shape,
    nothing is changed."""
    import ifcopenshell.express.rule_executor as rx

    code, _ = rules_code(schema_identifier)
    if code is None or getattr(rx, "ast", None) is not ast:
        yield
        return

    class _Parse:  # the executor's ast.parse gives an empty module (nothing to rewrite) ...
        parse = staticmethod(lambda source, *a, **k: ast.Module(body=[], type_ignores=[]))

    with _LOCK:
        rx.ast = _Parse
        rx.compile = lambda *a, **k: code  # ... and its compile() the cached rules
        try:
            yield
        finally:
            rx.ast = ast
            del rx.compile
