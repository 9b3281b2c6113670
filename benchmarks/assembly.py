"""Time reading and assembling the bundled vehicle in every gear, against reading alone."""

import time

from torsionkit.toolkit import assemble, read_model


def main() -> None:
    start = time.perf_counter()
    model = read_model("compact-fwd")
    read_s = time.perf_counter() - start
    configurations = [(g, m) for g in ["neutral", 1, 2, 3, 4, 5] for m in ("fixed", "flexible")]
    start = time.perf_counter()
    repeats = 20
    for _ in range(repeats):
        for gear, mounts in configurations:
            assemble(model, gear, mounts)
    per_assembly = (time.perf_counter() - start) / (repeats * len(configurations))
    print(f"read + validate + check compact-fwd (12 configurations): {read_s * 1e3:.1f} ms")
    print(f"assemble one configuration: {per_assembly * 1e3:.2f} ms")
    print(f"ratio read/assemble: {read_s / per_assembly:.1f}")


if __name__ == "__main__":
    main()
