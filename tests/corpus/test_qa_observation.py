"""The rule-based observer is deterministic and digit-free; the vision observer talks HTTP."""

import json
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer
from typing import ClassVar

import pytest

from rootscope import synthetic
from rootscope.corpus.extract import tree_features
from rootscope.corpus.observation import VisionObserver, describe
from rootscope.errors import RootscopeError

WIDE = {
    "spread_ratio": 2.0,
    "length_fraction_by_third": [0.7, 0.2, 0.1],
    "branching_density_by_third": [0.6, 0.2, 0.1],
    "asymmetry": 0.1,
    "tortuosity": 1.02,
    "axial_angle_from_vertical_deg": 60.0,
}
DEEP = {
    "spread_ratio": 0.3,
    "length_fraction_by_third": [0.2, 0.3, 0.5],
    "branching_density_by_third": [0.1, 0.2, 0.4],
    "asymmetry": 0.6,
    "tortuosity": 1.3,
    "axial_angle_from_vertical_deg": 5.0,
}


def test_wide_shallow_system_is_described_as_such():
    text = describe(WIDE, {"1": 6})
    assert "wider than it is deep" in text and "upper third" in text
    assert "densest near the top" in text and "balanced" in text and "straight" in text
    assert "Many spreading" in text


def test_deep_one_sided_tortuous_system():
    text = describe(DEEP, {"1": 1})
    assert "deeper than it is wide" in text and "lower third" in text
    assert "denser with depth" in text and "one-sided" in text and "tortuous" in text
    assert "single steep" in text


def test_observation_is_deterministic_and_has_no_digits():
    f = tree_features(synthetic.random_root_system(n_laterals=10, rng=3, units="mm"))
    assert describe(f, {"1": 1}) == describe(dict(f), {"1": 1})
    assert not any(c.isdigit() for c in describe(f, {"1": 1}))


class _Handler(BaseHTTPRequestHandler):
    seen: ClassVar[list] = []

    def do_POST(self):
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        _Handler.seen.append((self.path, self.headers.get("Authorization"), body))
        out = json.dumps({"choices": [{"message": {"content": "A deep,\n narrow system."}}]}).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(out)))
        self.end_headers()
        self.wfile.write(out)

    def log_message(self, *a):
        pass


def test_vision_observer_sends_the_png_and_returns_the_text(tmp_path):
    png = tmp_path / "x.png"
    png.write_bytes(b"\x89PNG fake")
    srv = HTTPServer(("127.0.0.1", 0), _Handler)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    try:
        obs = VisionObserver(f"http://127.0.0.1:{srv.server_port}/v1", "gpt-4o", api_key="k", timeout=5)
        assert obs.observe({}, png) == "A deep, narrow system."
    finally:
        srv.shutdown()
    path, auth, body = _Handler.seen[-1]
    assert path == "/v1/chat/completions" and auth == "Bearer k" and body["model"] == "gpt-4o"
    content = body["messages"][0]["content"]
    assert content[1]["image_url"]["url"].startswith("data:image/png;base64,")


def test_vision_observer_unreachable_is_a_one_line_error(tmp_path):
    png = tmp_path / "x.png"
    png.write_bytes(b"x")
    with pytest.raises(RootscopeError, match="cannot reach"):
        VisionObserver("http://127.0.0.1:9/v1", "m", timeout=2).observe({}, png)
