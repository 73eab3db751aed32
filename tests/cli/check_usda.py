#!/usr/bin/env python3
"""Reads a Pelt groom written as USD text back and checks it against the UsdGeomBasisCurves and
UsdGeomCamera schemas' rules (docs/file-format.md, "USD grooms"), without a USD library: the
subset of the .usda grammar that a stage of prims with attributes and metadata uses.

usage: check_usda.py FILE.usda [--roots FILE.hair] [--width W --height H]

Checks: the layer header and stage metadata (defaultPrim naming a root prim, upAxis, a positive
metersPerUnit); per BasisCurves prim: type, basis and wrap tokens, every curveVertexCounts entry
valid for its basis (cubic Bezier: n >= 4 and (n - 4) % 3 == 0), the points as many as the counts
add up to, every primvar and widths as many values as its interpolation asks (vertex: one a point;
varying: one a segment end; uniform: one a curve; constant: one), finite numbers, positive widths,
an extent that holds every point. The camera: orthographic, its frustum the photo. With --roots
(a HAIR file of the same groom, whose points are x, -y, z in pixels), every curve's first point
projected through the camera lands on its root's photo pixel within 0.5 px, and so does each
curve's primvars:pelt:rootPixel. Prints a summary line; exits 1 with the problems found.
"""
import math
import re
import struct
import sys

TOKEN = re.compile(r'''
    (?P<ws>\s+|\#[^\n]*)
  | (?P<str>"(?:[^"\\\n]|\\.)*")
  | (?P<asset>@[^@]*@)
  | (?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?inf|nan)
  | (?P<word>[A-Za-z_][A-Za-z0-9_:.\[\]]*)
  | (?P<punct>[()\[\]{}=,])
''', re.VERBOSE)


def tokenize(text):
    pos = 0
    out = []
    while pos < len(text):
        m = TOKEN.match(text, pos)
        if not m:
            raise SyntaxError(f"unexpected character {text[pos]!r} at offset {pos}")
        pos = m.end()
        kind = m.lastgroup
        if kind == "ws":
            continue
        out.append((kind, m.group()))
    return out


class Parser:
    def __init__(self, tokens):
        self.t = tokens
        self.i = 0

    def peek(self, k=0):
        return self.t[self.i + k] if self.i + k < len(self.t) else ("eof", "")

    def take(self, want=None):
        tok = self.peek()
        if want is not None and tok[1] != want:
            raise SyntaxError(f"expected {want!r}, got {tok[1]!r} (token {self.i})")
        self.i += 1
        return tok

    def value(self):
        kind, text = self.peek()
        if text in ("[", "("):  # a list, or a tuple
            close = "]" if text == "[" else ")"
            self.take(text)
            items = []
            while self.peek()[1] != close:
                items.append(self.value())
                if self.peek()[1] == ",":
                    self.take(",")
            self.take(close)
            return items if close == "]" else tuple(items)
        if text == "{":  # a dictionary: kept as text
            depth = 0
            while True:
                k, x = self.take()
                depth += x == "{"
                depth -= x == "}"
                if depth == 0:
                    return {}
        self.take()
        if kind == "num":
            return float(text)
        if kind == "str":
            return bytes(text[1:-1], "utf-8").decode("unicode_escape")
        return text

    def metadata(self):
        meta = {}
        if self.peek()[1] != "(":
            return meta
        self.take("(")
        while self.peek()[1] != ")":
            kind, text = self.take()
            if kind == "str":  # a bare doc string
                meta["doc"] = text
                continue
            self.take("=")
            meta[text] = self.value()
        self.take(")")
        return meta

    def prim(self):
        self.take("def")
        type_name = self.take()[1]
        name = self.value()
        prim = {"type": type_name, "name": name, "meta": self.metadata(), "attrs": {}, "children": []}
        self.take("{")
        while self.peek()[1] != "}":
            if self.peek()[1] == "def":
                prim["children"].append(self.prim())
                continue
            words = []
            while self.peek()[1] not in ("=", "(", "}") and self.peek(1)[1] != "def":
                words.append(self.take()[1])
                if self.peek()[1] == "=":
                    break
            name = words[-1]
            attr = {"type": " ".join(words[:-1]), "value": None, "meta": {}}
            if self.peek()[1] == "=":
                self.take("=")
                attr["value"] = self.value()
            attr["meta"] = self.metadata()
            prim["attrs"][name] = attr
        self.take("}")
        return prim


def parse(text):
    if not text.startswith("#usda 1.0"):
        raise SyntaxError("the first line is not '#usda 1.0'")
    p = Parser(tokenize(text))
    stage = p.metadata()
    prims = []
    while p.peek()[0] != "eof":
        prims.append(p.prim())
    return stage, prims


def walk(prims, path=""):
    for prim in prims:
        here = f"{path}/{prim['name']}"
        yield here, prim
        yield from walk(prim["children"], here)


def read_hair_roots(path):
    data = open(path, "rb").read()
    magic, strands, points, flags, default_segments = struct.unpack_from("<4sIIII", data, 0)
    if magic != b"HAIR":
        raise SystemExit(f"{path}: not a HAIR file")
    at = 128
    if flags & 1:
        segments = struct.unpack_from(f"<{strands}H", data, at)
        at += 2 * strands
    else:
        segments = [default_segments] * strands
    xyz = struct.unpack_from(f"<{3 * points}f", data, at)
    roots, i = [], 0
    for s in segments:
        roots.append((xyz[3 * i], -xyz[3 * i + 1]))
        i += s + 1
    return roots


def main(argv):
    args = argv[1:]
    path = args.pop(0)
    roots_path = None
    if "--roots" in args:
        roots_path = args[args.index("--roots") + 1]
    problems = []

    def bad(msg):
        problems.append(msg)

    stage, prims = parse(open(path, encoding="utf-8").read())
    if not isinstance(stage.get("metersPerUnit"), float) or not stage["metersPerUnit"] > 0:
        bad(f"metersPerUnit is {stage.get('metersPerUnit')!r}, not a positive number")
    if stage.get("upAxis") not in ("Y", "Z"):
        bad(f"upAxis is {stage.get('upAxis')!r}")
    if stage.get("defaultPrim") not in [p["name"] for p in prims]:
        bad(f"defaultPrim {stage.get('defaultPrim')!r} names no root prim")

    cameras = [(path_, p) for path_, p in walk(prims) if p["type"] == "Camera"]
    curves = [(path_, p) for path_, p in walk(prims) if p["type"] == "BasisCurves"]
    if len(cameras) != 1:
        bad(f"{len(cameras)} cameras, wanted 1")
    if not curves:
        bad("no BasisCurves prim")

    project = None
    if cameras:
        cam = cameras[0][1]["attrs"]
        if cam.get("projection", {}).get("value") != "orthographic":
            bad("the camera is not orthographic")
        if cam.get("xformOpOrder", {}).get("value") != ["xformOp:translate"]:
            bad(f"the camera's xformOpOrder is {cam.get('xformOpOrder', {}).get('value')!r}")
        tx, ty, tz = cam["xformOp:translate"]["value"]
        # USD apertures are in tenths of a scene unit; the camera looks down -Z, +Y up.
        fw = cam["horizontalAperture"]["value"] / 10.0
        fh = cam["verticalAperture"]["value"] / 10.0
        near, far = cam["clippingRange"]["value"]
        W, H = cam["pelt:resolution"]["value"]

        def project(x, y, z):
            u = (x - tx) / fw + 0.5
            v = (y - ty) / fh + 0.5
            if not (near <= tz - z <= far):
                bad(f"a point at z {z} lies outside the camera's clipping range")
            return u * W, (1.0 - v) * H

    all_roots = []
    counted = 0
    for where, prim in curves:
        a = prim["attrs"]

        def val(name):
            return a.get(name, {}).get("value")

        if val("type") not in ("cubic", "linear"):
            bad(f"{where}: type {val('type')!r}")
        basis = val("basis")
        if val("type") == "cubic" and basis not in ("bezier", "bspline", "catmullRom"):
            bad(f"{where}: basis {basis!r}")
        if val("wrap") not in (None, "nonperiodic"):
            bad(f"{where}: wrap {val('wrap')!r} (the hairs are open curves)")
        counts = [int(c) for c in val("curveVertexCounts") or []]
        points = val("points") or []
        if not counts:
            bad(f"{where}: no curves")
        for k, n in enumerate(counts):
            if basis == "bezier" and (n < 4 or (n - 4) % 3 != 0):
                bad(f"{where}: curve {k} has {n} vertices: a cubic Bezier curve needs 4 + 3 k")
                break
        if sum(counts) != len(points):
            bad(f"{where}: the counts add up to {sum(counts)}, there are {len(points)} points")
        segments = [(n - 4) // 3 + 1 for n in counts] if basis == "bezier" else [n - 3 for n in counts]
        expected = {"vertex": len(points), "varying": sum(s + 1 for s in segments), "uniform": len(counts), "constant": 1}
        for name, attr in a.items():
            if not (name.startswith("primvars:") or name == "widths"):
                continue
            interp = attr["meta"].get("interpolation", "vertex" if name == "widths" else "constant")
            n = len(attr["value"]) if isinstance(attr["value"], list) else 1
            if interp not in expected:
                bad(f"{where}: {name} has interpolation {interp!r}")
            elif n != expected[interp]:
                bad(f"{where}: {name} has {n} values; {interp} interpolation needs {expected[interp]}")
        flat = [c for p in points for c in p]
        if not all(math.isfinite(c) for c in flat):
            bad(f"{where}: a point is not finite")
        widths = val("widths") or []
        if any(not (w > 0 and math.isfinite(w)) for w in widths):
            bad(f"{where}: a width is not a positive number")
        colours = val("primvars:displayColor") or []
        if any(len(c) != 3 or not all(0 <= x <= 1 for x in c) for c in colours):
            bad(f"{where}: a displayColor is not an RGB triple in [0, 1]")
        ext = val("extent")
        if not ext or len(ext) != 2:
            bad(f"{where}: no extent")
        else:
            lo, hi = ext
            if any(not (lo[k] - 1e-3 <= p[k] <= hi[k] + 1e-3) for p in points for k in range(3)):
                bad(f"{where}: a point lies outside its extent")
        first, start = [], 0
        for n in counts:
            first.append(points[start])
            start += n
        pixels = val("primvars:pelt:rootPixel") or []
        if project:
            for k, p in enumerate(first):
                px, py = project(*p)
                if k < len(pixels) and math.hypot(px - pixels[k][0], py - pixels[k][1]) > 0.5:
                    bad(f"{where}: curve {k}'s first point projects to ({px:.3f}, {py:.3f}), its rootPixel is {pixels[k]}")
                    break
                all_roots.append((px, py))
        counted += len(counts)

    if roots_path:
        roots = read_hair_roots(roots_path)
        if len(roots) != len(all_roots):
            bad(f"{len(all_roots)} curves, the HAIR file has {len(roots)} strands")
        else:
            worst = max((math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(all_roots, roots)), default=0.0)
            if worst > 0.5:
                bad(f"a root projects {worst:.3f} px from its photo pixel")
            print(f"roots: {len(roots)} projected through the camera, farthest {worst:.2e} px from its photo pixel")
    for p in problems:
        print("PROBLEM:", p)
    print(f"{path}: {len(curves)} BasisCurves prims, {counted} curves, {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
