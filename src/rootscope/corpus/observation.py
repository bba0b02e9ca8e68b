"""The Observation: a short description of a root system's shape.

The default observer is rule-based and deterministic: it reads the projections of the
extracted skeleton (``extract.tree_features``: width-to-depth ratio, length share and
branching density per depth third, asymmetry around the base axis, tortuosity, angle
of the first-order roots) and writes one sentence per aspect, using fixed absolute
thresholds (below), so the same skeleton always gets the same text and the text never
contains digits (numbers belong to the Evidence block).

An optional ``VisionObserver`` asks a vision model behind any OpenAI-compatible
``/chat/completions`` endpoint (OpenAI, vLLM, Ollama, llama.cpp server) to write the
observation from the skeleton PNG instead, as the paper does with GPT-4o; it falls back
to nothing clever: errors are raised as RootscopeError so a build can decide.
``skeleton_png`` draws (once) the PNG of a plant's extracted skeleton that it reads.
"""

from __future__ import annotations

import base64
import json
import urllib.error
import urllib.request
from pathlib import Path

from ..errors import RootscopeError
from ..render import render_tree_png
from .extract import EXTRACTED_TREE, read_tree

THIRD_NAMES = ("upper", "middle", "lower")

#: absolute thresholds of the rule-based observer
SPREAD_WIDE, SPREAD_NARROW = 1.2, 0.6
ASYM_BALANCED, ASYM_ONE_SIDED = 0.2, 0.45
TORT_STRAIGHT, TORT_TORTUOUS = 1.05, 1.15
AXIAL_STEEP, AXIAL_SPREADING = 20.0, 45.0
CONCENTRATION = 0.45  # a third holding this share of the length "holds most of it"
DENSITY_RATIO = 1.5  # densest / sparsest third beyond this is a gradient


def describe(features: dict, count_per_order: dict | None = None) -> str:
    """Return the rule-based observation of one plant's shape features."""
    s = []
    sr = float(features.get("spread_ratio", 0.0))
    if sr > SPREAD_WIDE:
        s.append("The root system is wider than it is deep, spreading laterally near the surface.")
    elif sr < SPREAD_NARROW:
        s.append("The root system is much deeper than it is wide, a narrow vertical column.")
    else:
        s.append("The root system is about as wide as it is deep.")
    n1 = int((count_per_order or {}).get("1", (count_per_order or {}).get(1, 0)) or 0)
    ang = float(features.get("axial_angle_from_vertical_deg", 0.0))
    steep = (
        "steep, nearly vertical"
        if ang < AXIAL_STEEP
        else "spreading, shallow-angled"
        if ang > AXIAL_SPREADING
        else "moderately inclined"
    )
    if n1 <= 1:
        s.append(f"A single {steep} axial root carries the branches.")
    elif n1 <= 4:
        s.append(f"A few {steep} axial roots start at the base.")
    else:
        s.append(f"Many {steep} axial roots start at the base as a cluster.")
    lf = list(features.get("length_fraction_by_third") or [0, 0, 0])
    k = max(range(3), key=lambda i: lf[i])
    if lf[k] >= CONCENTRATION:
        s.append(f"Most of the root length lies in the {THIRD_NAMES[k]} third of the depth.")
    else:
        s.append("Root length is spread over the depth without a strong concentration.")
    bd = list(features.get("branching_density_by_third") or [0, 0, 0])
    pos = [b for b in bd if b > 0]
    if len(pos) >= 2 and max(bd) > DENSITY_RATIO * min(pos):
        hi = max(range(3), key=lambda i: bd[i])
        lo = min((i for i in range(3) if bd[i] > 0), key=lambda i: bd[i])
        if bd[0] >= bd[1] >= bd[2]:
            s.append("Branching is densest near the top and thins out with depth.")
        elif bd[0] <= bd[1] <= bd[2]:
            s.append("Branching becomes denser with depth.")
        else:
            s.append(
                f"Branching is densest in the {THIRD_NAMES[hi]} third and sparsest in the {THIRD_NAMES[lo]} third."
            )
    elif max(bd) == 0:
        s.append("There are hardly any lateral branches.")
    else:
        s.append("Branching density is even along the depth.")
    a = float(features.get("asymmetry", 0.0))
    if a < ASYM_BALANCED:
        s.append("Roots are balanced around the base.")
    elif a < ASYM_ONE_SIDED:
        s.append("The system is somewhat one-sided.")
    else:
        s.append("The system is strongly one-sided, with most length to one side of the base.")
    t = float(features.get("tortuosity", 1.0))
    if t < TORT_STRAIGHT:
        s.append("Roots are straight.")
    elif t < TORT_TORTUOUS:
        s.append("Roots are slightly wavy.")
    else:
        s.append("Roots are tortuous, bending often along their length.")
    return " ".join(s)


class RuleObserver:
    """The deterministic observer (the default)."""

    name = "rules"

    def observe(self, record: dict, png_path=None) -> str:
        return describe(record.get("features") or {}, record.get("traits", {}).get("count_per_order"))


VISION_PROMPT = (
    "This picture shows the skeleton of a plant root system in three orthographic views "
    "(front, side, top), coloured by root order. In at most five short sentences describe "
    "its shape: spread versus depth, where the root length concentrates by depth third, "
    "symmetry around the base, how straight or tortuous the roots are, and how branching "
    "density changes with depth. Do not write any numbers."
)


class VisionObserver:
    """Asks a vision model (OpenAI-compatible chat completions) to describe the PNG.

    Parameters
    ----------
    base_url : str
        Endpoint root, e.g. "https://api.openai.com/v1" or "http://localhost:8000/v1".
    model : str
        Model name, e.g. "gpt-4o".
    api_key : str or None
        Sent as a Bearer token when given.
    timeout : float, default 60
        Seconds per request.
    """

    name = "vision"

    def __init__(
        self, base_url: str, model: str, api_key: str | None = None, timeout: float = 60.0, prompt: str = VISION_PROMPT
    ):
        self.base_url = base_url.rstrip("/")
        self.model = model
        self.api_key = api_key
        self.timeout = timeout
        self.prompt = prompt

    def observe(self, record: dict, png_path=None) -> str:
        if png_path is None:
            raise RootscopeError("the vision observer needs a skeleton PNG")
        with open(png_path, "rb") as f:
            data = base64.b64encode(f.read()).decode("ascii")
        body = {
            "model": self.model,
            "temperature": 0,
            "messages": [
                {
                    "role": "user",
                    "content": [
                        {"type": "text", "text": self.prompt},
                        {"type": "image_url", "image_url": {"url": f"data:image/png;base64,{data}"}},
                    ],
                }
            ],
        }
        return self._post(body, png_path)

    def _post(self, body: dict, png_path) -> str:
        headers = {"Content-Type": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        req = urllib.request.Request(
            f"{self.base_url}/chat/completions", data=json.dumps(body).encode(), headers=headers, method="POST"
        )
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as r:
                reply = json.loads(r.read().decode())
            text = reply["choices"][0]["message"]["content"]
        except urllib.error.HTTPError as e:
            raise RootscopeError(f"vision observer: HTTP {e.code} from {self.base_url}", png_path) from None
        except (urllib.error.URLError, OSError) as e:
            raise RootscopeError(f"vision observer: cannot reach {self.base_url} ({e})", png_path) from None
        except (KeyError, IndexError, ValueError, TypeError):
            raise RootscopeError(
                "vision observer: unexpected reply (no choices[0].message.content)", png_path
            ) from None
        return " ".join(str(text).split())


def skeleton_png(plant_dir, path=None):
    """Return the path of a PNG of the plant's extracted skeleton (drawn once, cached)."""
    plant_dir = Path(plant_dir)
    out = Path(path) if path else plant_dir / "extracted.png"
    if not out.is_file():
        render_tree_png(read_tree(plant_dir / EXTRACTED_TREE), out, title=plant_dir.name)
    return out
