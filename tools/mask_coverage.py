"""Compares rendered models with a capture's masks pixel by pixel: how much of the mask a
model leaves uncovered and how much it covers outside the mask, as shares of the mask's
area (docs/benchmarks.md, issue 16, tenth part: the trained models are too thin).

Run, with renders from `vinecs render --mesh posed.ply --cameras cameras.json --camera C`
(the background is the colour of the render's top-left pixel):
    python3 tools/mask_coverage.py RENDER.png MASK.png [RENDER.png MASK.png ...]

A mask pixel is foreground when its first channel is above 127. Reads 8-bit PNGs
(grey, grey+alpha, RGB, RGBA; not interlaced, not palette) with the stdlib only.
"""
import struct
import sys
import zlib

CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}


def read_png(path):
    """Rows of pixel tuples."""
    try:
        data = open(path, "rb").read()
    except OSError as e:
        raise SystemExit(f"{path}: {e}")
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise SystemExit(f"{path}: not a PNG")
    i, idat, header = 8, b"", None
    while i + 8 <= len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        kind, body = data[i + 4:i + 8], data[i + 8:i + 8 + n]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        i += 12 + n
    if header is None:
        raise SystemExit(f"{path}: no IHDR chunk")
    w, h, depth, colour, _, _, interlace = header
    if depth != 8 or colour not in CHANNELS or interlace:
        raise SystemExit(f"{path}: only 8-bit, non-interlaced grey/RGB(A) PNGs are read")
    bpp = CHANNELS[colour]
    stride = w * bpp
    try:
        raw = zlib.decompress(idat)
    except zlib.error as e:
        raise SystemExit(f"{path}: corrupt image data ({e})")
    if len(raw) < h * (stride + 1):
        raise SystemExit(f"{path}: truncated image data")
    rows, prev, p = [], bytearray(stride), 0
    for _ in range(h):
        kind, line = raw[p], raw[p + 1:p + 1 + stride]
        p += 1 + stride
        cur = bytearray(stride)
        for x in range(stride):
            a = cur[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if kind == 0:
                v = line[x]
            elif kind == 1:
                v = line[x] + a
            elif kind == 2:
                v = line[x] + b
            elif kind == 3:
                v = line[x] + (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                v = line[x] + (a if pa <= pb and pa <= pc else (b if pb <= pc else c))
            cur[x] = v & 255
        rows.append([tuple(cur[x * bpp:(x + 1) * bpp]) for x in range(w)])
        prev = cur
    return rows


def main(args):
    if not args or len(args) % 2:
        raise SystemExit(__doc__)
    over = under = area = 0
    for render_path, mask_path in zip(args[::2], args[1::2]):
        render, mask = read_png(render_path), read_png(mask_path)
        if len(render) != len(mask) or len(render[0]) != len(mask[0]):
            raise SystemExit(f"{render_path} and {mask_path}: sizes differ")
        background = render[0][0]
        for render_row, mask_row in zip(render, mask):
            for r, m in zip(render_row, mask_row):
                covered, inside = r != background, m[0] > 127
                over += covered and not inside
                under += inside and not covered
                area += inside
    if area == 0:
        raise SystemExit("the masks are empty")
    print(f"covered, not in the mask: {100 * over / area:.2f} %; "
          f"in the mask, not covered: {100 * under / area:.2f} % "
          f"of {area} mask pixels")


if __name__ == "__main__":
    main(sys.argv[1:])
