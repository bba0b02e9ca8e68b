"""Load test of ``rootscope serve``: concurrent chats and uploads on loopback, bounded, stops by itself.

Starts ``rootscope serve`` on a free loopback port with a fresh data folder, uploads the demo
scan once (the plant the chats ask about) and asks one warm-up question (the model loads
lazily), then sends at the same moment ``--chats`` chat requests (``POST
/v1/chat/completions`` naming the plant) and ``--uploads`` uploads of the demo scan. It
reports per kind the p50/p95 latency, the share of 503s and any other status; then waits
for every accepted job and checks each one: done, its plant's traits those of the demo scan
(70 roots), its five output files there and its traits JSON readable. Memory is the server
process' resident set at the end and its peak (VmHWM). The server is stopped at the end,
whatever happens; every wait has a limit (``--timeout``).

    flock /tmp/cpu.lock python benchmarks/web_load.py --json out/web_load.json
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "src" / "rootscope" / "data" / "demo_root.ply"
TINY = ROOT / "src" / "rootscope" / "data" / "analyst_tiny"
QUESTION = "What is the total root length?"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def percentile(values: list, q: float) -> float | None:
    if not values:
        return None
    v = sorted(values)
    return v[min(len(v) - 1, max(0, round(q * (len(v) - 1))))]


def memory_mb(pid: int) -> dict:
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = round(int(value.split()[0]) / 1024, 1)
    return {"rss_mb": out.get("VmRSS"), "peak_rss_mb": out.get("VmHWM")}


def summary(results: list) -> dict:
    codes: dict = {}
    for r in results:
        codes[str(r["status"])] = codes.get(str(r["status"]), 0) + 1
    ok = [r["seconds"] for r in results if r["status"] in (200, 202)]
    busy = [r["seconds"] for r in results if r["status"] == 503]
    return {
        "n": len(results),
        "status_codes": codes,
        "share_503": round(len(busy) / len(results), 3) if results else None,
        "other_5xx": sum(1 for r in results if r["status"] >= 500 and r["status"] != 503),
        "errors": [r["error"] for r in results if r.get("error")][:5],
        "ok_p50_s": percentile(ok, 0.5),
        "ok_p95_s": percentile(ok, 0.95),
        "all_p50_s": percentile([r["seconds"] for r in results], 0.5),
        "all_p95_s": percentile([r["seconds"] for r in results], 0.95),
        "busy_p50_s": percentile(busy, 0.5),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--chats", type=int, default=50)
    ap.add_argument("--uploads", type=int, default=20)
    ap.add_argument("--model", default=str(TINY), help="the analyst (default: the tiny shipped model)")
    ap.add_argument("--timeout", type=float, default=900, help="the most seconds any wait takes")
    ap.add_argument("--json", help="write the report here")
    ap.add_argument("--serve-args", default="", help="more `rootscope serve` options, e.g. '--max-waiting 16'")
    args = ap.parse_args()

    data = Path(tempfile.mkdtemp(prefix="rootscope-load-"))
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    cmd = [
        sys.executable,
        "-m",
        "rootscope.cli",
        "serve",
        "--data",
        str(data),
        "--port",
        str(port),
        "--model",
        args.model,
        *args.serve_args.split(),
    ]
    server = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    report: dict = {"command": " ".join(["python", *sys.argv]), "serve": " ".join(cmd[2:]), "model": args.model}
    try:
        client = httpx.Client(base_url=url, timeout=args.timeout)
        end = time.monotonic() + 60
        while True:
            try:
                client.get("/healthz")
                break
            except httpx.TransportError:
                if time.monotonic() > end or server.poll() is not None:
                    raise SystemExit(f"the server did not start: {server.stderr.read().decode()[-2000:]}") from None
                time.sleep(0.1)
        demo = DEMO.read_bytes()
        jid = client.post("/api/upload", files=[("files", ("demo_root.ply", demo))]).json()["jobs"][0]["job"]
        while (job := client.get(f"/api/jobs/{jid}").json())["status"] not in ("done", "failed"):
            time.sleep(0.2)
        pid = job["plants"][0]
        model_id = client.get("/v1/models").json()["data"][0]["id"]
        body = {"model": model_id, "messages": [{"role": "user", "content": QUESTION}], "plants": [pid]}
        t = time.perf_counter()
        client.post("/v1/chat/completions", json=body).raise_for_status()
        report["warmup_chat_s"] = round(time.perf_counter() - t, 2)  # includes loading the model
        report["memory_before"] = memory_mb(server.pid)

        results: dict = {"chat": [], "upload": []}
        lock = threading.Lock()
        start = threading.Barrier(args.chats + args.uploads)

        def request(kind: str, k: int):
            start.wait()
            t0 = time.perf_counter()
            rec: dict = {"kind": kind}
            try:
                with httpx.Client(base_url=url, timeout=args.timeout) as c:
                    if kind == "chat":
                        r = c.post("/v1/chat/completions", json=body)
                    else:
                        r = c.post("/api/upload", files=[("files", (f"load_{k:02d}.ply", demo))])
                        if r.status_code == 202:
                            rec["jobs"] = [j["job"] for j in r.json()["jobs"]]
                rec["status"] = r.status_code
                if r.status_code == 200 and kind == "chat":
                    rec["answered"] = bool(r.json()["choices"][0]["message"]["content"])
            except httpx.HTTPError as e:
                rec["status"], rec["error"] = -1, f"{type(e).__name__}: {e}"
            rec["seconds"] = round(time.perf_counter() - t0, 3)
            with lock:
                results[kind].append(rec)

        threads = [threading.Thread(target=request, args=("chat", k)) for k in range(args.chats)]
        threads += [threading.Thread(target=request, args=("upload", k)) for k in range(args.uploads)]
        t0 = time.perf_counter()
        for th in threads:
            th.start()
        for th in threads:
            th.join(args.timeout)
        report["requests_wall_s"] = round(time.perf_counter() - t0, 2)
        report["chat"] = summary(results["chat"])
        report["chat"]["answered"] = sum(1 for r in results["chat"] if r.get("answered"))
        report["upload"] = summary(results["upload"])

        accepted = [j for r in results["upload"] for j in r.get("jobs", [])]
        end = time.monotonic() + args.timeout
        jobs = {}
        while time.monotonic() < end:
            jobs = {j: client.get(f"/api/jobs/{j}").json() for j in accepted}
            if all(x["status"] in ("done", "failed") for x in jobs.values()):
                break
            time.sleep(0.5)
        report["jobs_wall_s"] = round(time.perf_counter() - t0, 2)
        bad = []
        for j, x in jobs.items():
            if x["status"] != "done" or len(x["plants"]) != 1:
                bad.append((j, x["status"], x.get("error")))
                continue
            p = client.get(f"/api/plants/{x['plants'][0]}").json()
            files_ok = all(client.get(u).status_code == 200 for u in p["downloads"].values())
            traits = client.get(p["downloads"]["json"]).json()
            if p["traits"]["root_count"]["value"] != 70 or traits["root_count"] != 70 or not files_ok:
                bad.append((j, "corrupted", p["traits"]["root_count"]))
        report["jobs"] = {"accepted": len(accepted), "done_and_checked": len(accepted) - len(bad), "lost_or_bad": bad}
        report["memory_end"] = memory_mb(server.pid)
        report["healthz_end"] = client.get("/healthz").json()
    finally:
        server.terminate()
        try:
            server.wait(20)
        except subprocess.TimeoutExpired:
            server.kill()
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text + "\n")
    ok = report["chat"]["other_5xx"] == 0 and report["upload"]["other_5xx"] == 0 and not report["jobs"]["lost_or_bad"]
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
