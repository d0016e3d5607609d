"""The host protocol's serve mode: one long-lived core process, a request per line each way."""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from bimadapt import hostapi as H

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"
OTHER = ROOT / "ifc_samples" / "butt_bevel.ifc"


def req(op, **kw):
    return {"protocol": H.PROTOCOL, "version": H.VERSION, "op": op, **kw}


class Server:
    """A real ``python -m bimadapt.hostapi --serve`` child; ``code`` runs in it before serve()."""

    def __init__(self, code=""):
        boot = f"import sys\nfrom bimadapt import hostapi\n{code}\nsys.exit(hostapi.serve())\n"
        self.err = tempfile.TemporaryFile()  # a pipe nobody reads could fill and block the server
        self.proc = subprocess.Popen([sys.executable, "-c", boot], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self.err)
        self.hello = self.read()

    def send(self, line: bytes):
        self.proc.stdin.write(line + b"\n")
        self.proc.stdin.flush()

    def read(self) -> dict:
        line = self.proc.stdout.readline()
        assert line.endswith(b"\n"), (line, self.stderr()[-2000:])
        return json.loads(line)

    def ask(self, request) -> dict:
        self.send(json.dumps(request).encode())
        return self.read()

    def stderr(self) -> bytes:
        self.err.seek(0)
        return self.err.read()

    def close(self):
        """Close stdin; (exit code, what else stdout held, stderr)."""
        if not self.proc.stdin.closed:
            self.proc.stdin.close()
        rest = self.proc.stdout.read()
        self.proc.wait(timeout=60)
        return self.proc.returncode, rest, self.stderr()


@pytest.fixture
def server():
    s = Server()
    yield s
    if s.proc.poll() is None:
        s.proc.kill()
        s.proc.wait()


def test_the_server_says_hello_then_answers_many_requests_in_order_and_ends_with_its_input(server):
    assert server.hello["ok"] and server.hello["op"] == H.HELLO_OP and server.hello["pid"] == server.proc.pid
    for i in range(12):
        r = server.ask(req("joints", model=str(MODEL if i % 2 else OTHER), id=i))
        assert r["ok"] and r["id"] == i and r["op"] == "joints"
        assert r["model"] == str(MODEL if i % 2 else OTHER)
    server.proc.stdin.close()
    code, rest, _ = server.close()
    assert code == 0 and rest == b""


def test_a_malformed_line_is_answered_with_an_error_and_the_server_goes_on(server):
    bad = [b"{not json", b"[1, 2]", b'"text"', b"\xff\xfe", json.dumps(req("nope")).encode(),
           json.dumps({**req("joints", model=str(MODEL)), "id": [1]}).encode(), b"[" * 100 + b"]" * 100]
    for n, line in enumerate(bad):
        server.send(line)
        r = server.read()
        assert r["ok"] is False and r["exit_code"] == 2 and "\n" not in r["error"], (line, r)
        assert len(r["error"]) <= H.MAX_ERROR_CHARS + 40
    server.send(b"")  # blank lines are skipped, not answered
    r = server.ask(req("joints", model=str(MODEL), id="after"))
    assert r["ok"] and r["id"] == "after"


def test_a_request_longer_than_the_limit_is_refused_and_the_next_answered(server):
    from bimadapt.limits import LIMITS

    server.send(b'{"pad": "' + b"x" * (LIMITS.request_bytes + 10) + b'"}')
    r = server.read()
    assert not r["ok"] and "more than" in r["error"] and "request line 1" in r["error"]
    assert server.ask(req("joints", model=str(MODEL), id=2))["id"] == 2


def test_a_requests_error_is_isolated_from_the_next(server, tmp_path):
    r = server.ask(req("preview", model=str(MODEL), joint="NO_SUCH_JOINT", id=1))
    assert not r["ok"] and "NO_SUCH_JOINT" in r["error"] and r["id"] == 1
    r = server.ask(req("joints", model=str(tmp_path / "missing.ifc"), id=2))
    assert not r["ok"] and "missing.ifc" in r["error"]
    r = server.ask(req("joints", model=str(MODEL), id=3))
    assert r["ok"] and r["id"] == 3 and r["joints"]


def test_an_internal_error_or_a_library_exiting_does_not_end_the_session():
    s = Server("def boom(model):\n    raise SystemExit(5)\nhostapi.OPS['joints'] = (boom, hostapi.OPS['joints'][1])")
    r = s.ask(req("joints", model=str(MODEL), id=1))
    assert not r["ok"] and r["exit_code"] == H.EXIT_INTERNAL and "SystemExit" in r["error"] and r["id"] == 1
    s.proc.stdin.write(json.dumps(req("joints", model=str(OTHER), id=2)).encode() + b"\n")
    r = s.ask(req("preview", model=str(MODEL), joint="NO_SUCH_JOINT", id=3))  # two lines at once: in order
    assert not r["ok"] and r["id"] == 2
    r = s.read()
    assert r["id"] == 3 and "NO_SUCH_JOINT" in r["error"]
    s.proc.stdin.close()
    assert s.close()[0] == 0


def test_nothing_but_protocol_lines_reach_stdout():
    # library output of every kind during a request: print, sys.stdout, the C level (fd 1), logging
    noisy = ("import os, logging\nreal = hostapi.joints\n"
             "def joints(model):\n    print('PRINTED'); sys.stdout.write('WRITTEN\\n'); sys.stdout.flush()\n"
             "    os.write(1, b'FD1\\n'); logging.getLogger('bimadapt').warning('LOGGED')\n    return real(model)\n"
             "hostapi.OPS['joints'] = (joints, hostapi.OPS['joints'][1])")
    s = Server(noisy)
    for i in range(3):
        assert s.ask(req("joints", model=str(MODEL), id=i))["ok"]
    s.proc.stdin.close()
    code, rest, err = s.close()
    assert code == 0 and rest == b""
    for word in (b"PRINTED", b"WRITTEN", b"FD1", b"LOGGED"):
        assert err.count(word) == 3, (word, err[-500:])


def test_a_model_changed_on_disk_is_loaded_again(server, tmp_path):
    m = tmp_path / "m.ifc"
    shutil.copyfile(MODEL, m)
    first = server.ask(req("joints", model=str(m)))["joints"]
    assert server.ask(req("joints", model=str(m)))["joints"] == first
    shutil.copyfile(OTHER, m)  # same path, another model
    os.utime(m, ns=(os.stat(MODEL).st_atime_ns, os.stat(MODEL).st_mtime_ns))  # even with an old mtime
    second = server.ask(req("joints", model=str(m)))["joints"]
    assert second == H.run(req("joints", model=str(OTHER)))["joints"] != first


def test_adapting_twice_on_a_warm_server_gives_the_files_of_a_fresh_run(server, tmp_path):
    # a short scan (a profile every 10 mm): refused, the program forced; the second run's scene is the kept one
    sim = server.ask(req("simulate", model=str(MODEL), out=str(tmp_path / "scan.npz"), step_mm=10.0, seed=3))
    assert sim["ok"], sim
    runs = []
    for k in range(2):
        geo = server.ask(req("adapt", model=str(MODEL), scan=sim["scan"], out_dir=str(tmp_path / f"out{k}"), force=True))
        assert geo["ok"], geo
        runs.append(geo)
    for name in ("joint.csv", "plan.csv", "plan_frames.json"):
        assert (tmp_path / "out0" / name).read_bytes() == (tmp_path / "out1" / name).read_bytes(), name
    assert runs[0]["layers"] == runs[1]["layers"] and runs[0]["figures"] == runs[1]["figures"]


def test_the_scene_cache_keys_on_path_size_and_mtime(tmp_path):
    from bimadapt.model import cache, load_model

    m = tmp_path / "m.ifc"
    shutil.copyfile(MODEL, m)
    assert load_model(m) is not load_model(m)  # off by default
    cache.enable(1)
    try:
        a = load_model(m)
        assert load_model(m) is a and load_model(str(m)) is a
        assert load_model(m, joint_ids=[next(iter(a.joints))]) is not a  # other joints asked for
        st = os.stat(m)
        os.utime(m, ns=(st.st_atime_ns, st.st_mtime_ns + 1000))
        b = load_model(m)
        assert b is not a and load_model(m) is b
        load_model(OTHER)  # the cache holds one: m's scene is dropped
        assert load_model(m) is not b
    finally:
        cache.enable(0)


def test_the_command_line_serves_too():
    exe = str(Path(sys.executable).parent / "bimadapt")
    p = subprocess.run([exe, "host", "--serve"], input=json.dumps(req("joints", model=str(MODEL), id=7)).encode() + b"\n",
                       capture_output=True, timeout=120)
    lines = [json.loads(x) for x in p.stdout.splitlines()]
    assert p.returncode == 0 and [r["op"] for r in lines] == [H.HELLO_OP, "joints"] and lines[1]["id"] == 7
    p = subprocess.run([exe, "host"], capture_output=True, timeout=120)
    assert p.returncode == 2 and b"--serve" in p.stderr
