"""DBSoC ternary images in numpy, by the rules of crates/algo/src/social/image.rs (default spec:
x in (-1, 5], y in (-3, 3], 0.1 m cells, person radius 0.15 m, velocity scale 1 s).

    python3 benches/peers/social_image_numpy.py FRAMES_PARQUET HEAD_F32

Renders every frame's people, times it, and compares the first frames with HEAD_F32 (lfdpipe's
images, raw little-endian f32, row-major). Prints: "render S s (N images), head: M of K equal".
"""

import sys
import time

import numpy as np
import pyarrow.parquet as pq

f32 = np.float32
X_MIN, X_MAX, Y_MAX, CELL, RADIUS, SCALE = (float(f32(v)) for v in (-1.0, 5.0, 3.0, 0.1, 0.15, 1.0))
ROWS = int(round((f32(X_MAX) - f32(X_MIN)) / CELL))
COLS = int(round(2 * Y_MAX / CELL))
DIAG = np.sqrt(ROWS * ROWS + COLS * COLS) * CELL


def cells(x, y):
    r = np.floor((X_MAX - x) / CELL)
    k = np.floor((Y_MAX - y) / CELL)
    ok = (r >= 0) & (k >= 0) & (r < ROWS) & (k < COLS)
    return r.astype(np.int64), k.astype(np.int64), ok


def render(people):
    img = np.zeros((ROWS, COLS), dtype=np.float32)
    rc = (np.arange(ROWS) + 0.5)
    kc = (np.arange(COLS) + 0.5)
    for p in people:
        rho, phi, rd, pd = (float(p[k]) for k in ("rho", "phi", "rho_dot", "phi_dot"))
        if not all(np.isfinite(v) for v in (rho, phi, rd, pd)):
            continue
        c, s = np.cos(phi), np.sin(phi)
        x, y = rho * c, rho * s
        r, k, ok = cells(np.array([x]), np.array([y]))
        if not ok[0]:
            continue
        value = 2.0 if p["primary"] else 1.0
        marks = [(r, k)]
        cx = X_MAX - rc * CELL
        cy = Y_MAX - kc * CELL
        near = (cx[:, None] - x) ** 2 + (cy[None, :] - y) ** 2 <= RADIUS * RADIUS
        img[near] = np.maximum(img[near], value)
        vt = rho * pd
        dx, dy = SCALE * (rd * c - vt * s), SCALE * (rd * s + vt * c)
        length = np.sqrt(dx * dx + dy * dy)
        if length > 2 * DIAG:
            cut = 2 * DIAG / length
            dx, dy, length = dx * cut, dy * cut, 2 * DIAG
        n = int(np.ceil(4 * length / CELL))
        if n > 0:
            t = np.arange(n + 1) / n
            lr, lk, lok = cells(x + t * dx, y + t * dy)
            marks.append((lr[lok], lk[lok]))
        for mr, mk in marks:
            img[mr, mk] = np.maximum(img[mr, mk], value)
    return img


def main():
    frames = pq.read_table(sys.argv[1], columns=["observation.people"]).column(0).to_pylist()
    head = np.fromfile(sys.argv[2], dtype="<f4").reshape(-1, ROWS, COLS)
    t = time.perf_counter()
    images = [render(p) for p in frames]
    secs = time.perf_counter() - t
    equal = sum(bool(np.array_equal(a, b)) for a, b in zip(images, head))
    print(f"render {secs:.2f} s ({len(images)} images), head: {equal} of {len(head)} equal")


if __name__ == "__main__":
    main()
