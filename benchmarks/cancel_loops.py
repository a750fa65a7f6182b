"""Four long loops cancelled by their clients: how soon their slots are free.

    python benchmarks/cancel_loops.py

`bifac3 serve --workers 2` (2 slots per worker, 4 in all) and a ~96 000-sample campaign; four
clients start the measured-data loop on it (retrying at once on 503 until their loop runs: the two
workers do not share connections evenly) and give up after 3 s; then four small fits are asked
by four clients, each retrying at once on 503 until answered: the time from the last client
leaving to each fit that got a slot being sent (target: within 1 s).
"""

from __future__ import annotations

import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import bifac3_model as bm  # noqa: E402
from tests.support.campaigns import GEOMETRY, LONG_LOOP, big_campaign_csv  # noqa: E402
from tests.support.servers import impatient_post, start_app  # noqa: E402


def main() -> None:
    db = str(Path(tempfile.mkdtemp()) / "cancel.sqlite3")
    proc, url = start_app(["app.cli", "serve", "--workers", "2", "--no-access-log"], db)
    try:
        ds = httpx.post(url + "/api/v1/datasets?name=big", content=big_campaign_csv(),
                        headers={"content-type": "text/csv"}, timeout=120).json()["id"]
        d, _ = bm.synthetic_campaign(bm.PROTOTYPE.geometry, bm.PROTOTYPE.identified, (), seed=1)
        fit = {"geometry": GEOMETRY, "data": {k: getattr(d, k).tolist() for k in ("t", "L", "p_c", "p_i", "p_e", "F")}}
        gone = []

        loop = LONG_LOOP | {"dataset_id": ds}
        clients = [threading.Thread(target=impatient_post, args=(url + "/api/v1/identified/loop", loop, 3, gone))
                   for _ in range(4)]
        for c in clients:
            c.start()
        time.sleep(2)
        busy = [httpx.post(url + "/api/v1/identified/fit", json=fit, timeout=60).status_code for _ in range(4)]
        for c in clients:
            c.join()
        left = max(gone)
        got = []

        def until_answered():  # retries at once on 503; the time its answered request was sent
            while True:
                sent = time.monotonic()
                if httpx.post(url + "/api/v1/identified/fit", json=fit, timeout=60).status_code == 200:
                    got.append(sent - left)
                    return
                if sent - left > 30:
                    return

        threads = [threading.Thread(target=until_answered) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        print(f"while the 4 loops ran, 4 fits got {busy} (503: every slot held); {len(gone)} clients gave up; "
              f"4 fits retried at once each got a slot, sent {', '.join(f'{g:.2f}' for g in sorted(got))} s after "
              f"the last client left")
    finally:
        proc.terminate()
        proc.wait(30)


if __name__ == "__main__":
    main()
