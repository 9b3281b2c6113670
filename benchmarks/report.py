"""Design-review report speed: the full demo report of the bundled study, time per section.

Runs ``torsionkit report compact-fwd-study`` (2 worker processes for harmonic balance and
simulations) twice: the first run includes loading the compiled kernels' cache and building the
controller maps when they are not cached yet; the second is the steady figure. Target: under 60 s on
this machine.
"""

import json
import tempfile
import time
from pathlib import Path

from torsionkit.cli.main import main


def run(out: Path) -> float:
    t0 = time.perf_counter()
    status = main(["report", "compact-fwd-study", "-o", str(out), "--quiet"])
    assert status == 0
    return time.perf_counter() - t0


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        first = run(Path(tmp) / "first")
        second = run(Path(tmp) / "second")
        timings = json.loads((Path(tmp) / "second" / "timings.json").read_text())
    print(f"full demo report: first run {first:.1f} s, second run {second:.1f} s (target < 60 s)")
    print(f"  analyses {timings['analyses_s']:.1f} s (2 workers)")
    for name, seconds in timings["sections_s"].items():
        print(f"  section {name:<28} {seconds:6.2f} s")
    print(f"  HTML {timings['html_s']:.2f} s, PDF {timings['pdf_s']:.2f} s")
    for variant, parts in timings["per_variant_s"].items():
        slow = sorted(parts.items(), key=lambda kv: -kv[1])[:4]
        print(f"  {variant}: " + ", ".join(f"{k} {v:.1f} s" for k, v in slow))
