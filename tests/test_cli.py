import subprocess
import sys
import time

import httpx


def test_bifac3_serve_starts_and_answers(tmp_path):
    port = 8765
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.time() + 20
        while True:
            try:
                r = httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1)
                break
            except httpx.TransportError:
                assert proc.poll() is None, proc.stdout.read().decode()
                assert time.time() < deadline, "server did not start"
                time.sleep(0.2)
        assert r.json() == {"status": "ok"}
        assert "BiFAC3" in httpx.get(f"http://127.0.0.1:{port}/", timeout=2).text
    finally:
        proc.terminate()
        proc.wait(10)
