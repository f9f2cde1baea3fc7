#!/usr/bin/env bash
# The review card in a real browser: `airlock demo` writes the candidate's card, headless
# Debian chromium renders it, and the rendered DOM must show every gate with the verdict the
# card's JSON gives it, the overall verdict, and both distribution plots as SVG.
#
# Usage: .ci/review_card_browser.sh [AIRLOCK_BINARY]   (default: builds `airlock` with cargo)
# (AIRLOCK_DEMO_COPY=DIR keeps a copy of the demo and the card JSON in DIR.)
# Needs: chromium (`apt-get install -y chromium`), python3. Exit 0 when the page renders and
# shows the verdicts; 1 when it does not; 2 when a tool is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

bin="${1:-}"
if [[ -z "$bin" ]]; then
    cargo build -q -p airlock
    bin="${CARGO_TARGET_DIR:-target}/debug/airlock"
fi
browser="$(command -v chromium || command -v chromium-browser || true)"
if [[ -z "$browser" ]]; then
    echo "review_card_browser: chromium is not installed (apt-get install -y chromium)" >&2
    exit 2
fi
command -v python3 >/dev/null || { echo "review_card_browser: python3 is missing" >&2; exit 2; }

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# The demo is the main job: it must pass (exit 0), and then its page must render.
# AIRLOCK_DEMO_FROM=DIR renders the demo a test already ran instead (DIR/demo, DIR/demo.json:
# the e2e test `demo_runs_the_whole_path…` writes them under AIRLOCK_DEMO_KEEP and fails unless
# the demo passed), so CI runs the demo once.
if [[ -n "${AIRLOCK_DEMO_FROM:-}" && -f "$AIRLOCK_DEMO_FROM/demo.json" && -d "$AIRLOCK_DEMO_FROM/demo" ]]; then
    echo "review_card_browser: rendering the demo the tests ran ($AIRLOCK_DEMO_FROM)"
    demo="$AIRLOCK_DEMO_FROM/demo"
    cp "$AIRLOCK_DEMO_FROM/demo.json" "$work/demo.json"
    python3 -c 'import json, sys; sys.exit(0 if json.load(open(sys.argv[1]))["ok"] is True else 1)' "$work/demo.json" || {
        echo "review_card_browser: the kept demo did not pass" >&2
        exit 1
    }
else
    demo="$work/demo"
    set +e
    env -u AIRLOCK_STORE -u AIRLOCK_POLICIES "$bin" demo --keep "$demo" --json > "$work/demo.json"
    status=$?
    set -e
    if [[ $status -ne 0 ]]; then
        echo "review_card_browser: airlock demo failed (exit $status)" >&2
        exit 1
    fi
fi
read -r card digest < <(python3 -c '
import json, sys
d = json.load(open(sys.argv[1]))
print(d["review_card"], d["candidate_digest"])' "$work/demo.json")
set +e
"$bin" review "$digest" --store "$demo/store" --policies "$demo/policies" --json > "$work/card.json"
status=$?
set -e
if [[ $status -ge 2 ]]; then
    echo "review_card_browser: airlock review failed (exit $status)" >&2
    exit 1
fi
# AIRLOCK_DEMO_COPY=DIR: keep a copy of the demo (store, policies, keys), its summary and
# the card's JSON in DIR, for the schemas step of .ci/run (one demo run serves both).
if [[ -n "${AIRLOCK_DEMO_COPY:-}" ]]; then
    cp -R "$demo" "$AIRLOCK_DEMO_COPY/demo"
    cp "$work/demo.json" "$work/card.json" "$AIRLOCK_DEMO_COPY/"
fi

"$browser" --headless --no-sandbox --disable-gpu --disable-dev-shm-usage \
    --user-data-dir="$work/profile" --dump-dom "file://$card" > "$work/dom.html" 2> "$work/chromium.log" || {
    echo "review_card_browser: chromium could not render $card:" >&2
    tail -5 "$work/chromium.log" >&2
    exit 1
}

python3 - "$work/card.json" "$work/dom.html" <<'PY'
import json, sys
from html.parser import HTMLParser

card = json.load(open(sys.argv[1]))
dom = open(sys.argv[2], encoding="utf-8").read()

class Rows(HTMLParser):
    """Collects each gate row's verdict cell text, the overall verdict and the figures."""
    def __init__(self):
        super().__init__()
        self.gates, self.figures, self.overall = {}, [], None
        self.gate = None
        self.in_verdict = False
        self.in_overall = False
        self.text = ""
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr" and "data-gate" in a and "data-verdict" in a:
            self.gate = a["data-gate"]
        if tag == "div" and a.get("id") == "overall":
            self.in_overall = True
        cls = a.get("class") or ""
        if "verdict" in cls.split() and (self.gate or self.in_overall):
            self.in_verdict, self.text = True, ""
        if tag == "figure" and a.get("id"):
            self.figures.append(a["id"])
        if tag == "svg" and self.figures:
            self.figures[-1] += ":svg"
    def handle_data(self, data):
        if self.in_verdict:
            self.text += data
    def handle_endtag(self, tag):
        if self.in_verdict and tag in ("td", "span"):
            if self.gate and self.gate not in self.gates:
                self.gates[self.gate] = self.text.strip()
            elif self.in_overall and self.overall is None:
                self.overall = self.text.strip()
            self.in_verdict = False
        if tag == "tr":
            self.gate = None
        if tag == "div":
            self.in_overall = False

p = Rows()
p.feed(dom)
bad = []
for g in card["gates"]:
    shown = p.gates.get(g["gate"])
    if shown != g["verdict"]:
        bad.append(f"gate {g['gate']}: rendered {shown!r}, card says {g['verdict']!r}")
if p.overall != card["verdict"]:
    bad.append(f"overall verdict: rendered {p.overall!r}, card says {card['verdict']!r}")
for fig in ("plot-fuel:svg", "plot-latency:svg"):
    if fig not in p.figures and card["comparison"]["distributions"]:
        bad.append(f"{fig.split(':')[0]}: no rendered SVG")
if bad:
    print("review_card_browser: the rendered page does not show the verdicts:", file=sys.stderr)
    for b in bad:
        print("  " + b, file=sys.stderr)
    sys.exit(1)
print(f"review_card_browser: {len(card['gates'])} gates rendered with their verdicts "
      f"(overall {card['verdict']}), plots {', '.join(f.split(':')[0] for f in p.figures)}")
PY
