"""Make traces/lit-mesh.jsonl: python traces/make_lit_mesh.py

The raster benchmark's scene at a size that runs in a second: about 2,000 lit, Gouraud-shaded,
z-buffered triangles of a wavy mesh in a 256x256 window, drawn 16 times with stratified sub-pixel
jitter (subpixmap), added with weight 1 and returned with scale 1/16: the antialiasing of section
3.3 of the paper.
Deterministic (the jitter's seed is fixed).
"""

from pathlib import Path

from archsim.tools.bench import write_bench_trace


def main(path: Path = Path(__file__).with_name("lit-mesh.jsonl")) -> None:
    write_bench_trace(path, passes=16, triangles=2000, size=256)


if __name__ == "__main__":
    main()
