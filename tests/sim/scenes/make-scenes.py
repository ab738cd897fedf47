#!/usr/bin/env python3
"""Regenerate the standard scenes' profiles and the mug handle mesh.

The JSON files and mug-handle.ply are committed; this script documents how
their numbers were made (run from this folder: python3 make-scenes.py).
"""
import json
import math


def arc(cr, cz, rad, a0, a1, n):
    """Points on a circle (degrees a0 -> a1, inclusive), in (r, z)."""
    return [(cr + rad * math.cos(math.radians(a0 + (a1 - a0) * i / n)),
             cz + rad * math.sin(math.radians(a0 + (a1 - a0) * i / n))) for i in range(n + 1)]


def clean(pts):
    out = []
    for r, z in pts:
        r = 0.0 if abs(r) < 1e-9 else round(r, 4)
        z = round(z, 4)
        if not out or (abs(out[-1][0] - r) > 1e-6 or abs(out[-1][1] - z) > 1e-6):
            out.append([r, z])
    return out


def wine_glass():
    p = [(0, 0), (33.5, 0)]
    p += arc(33.5, 1.0, 1.0, -90, 90, 6)              # rounded foot edge
    p += [(30, 2.2), (12, 3.4), (6, 4.6)]             # foot top, rising to the stem
    p += arc(6.0, 8.0, 2.5, -90, -180, 5)             # fillet into the stem
    # stem r = 3.5 up to 66, fillet out into the bowl
    p += [(3.5, 66.0)]
    a, b, zc = 38.0, 45.0, 117.0                      # bowl outer: ellipse, bottom at z = 72
    phi0 = math.asin(5.5 / a)
    p += arc(6.0, 66.0, 2.5, 180, 120, 4)
    phir = math.acos((zc - 150.0) / b)
    n = 40
    for i in range(n + 1):
        ph = phi0 + (phir - phi0) * i / n
        p.append((a * math.sin(ph), zc - b * math.cos(ph)))
    ro = a * math.sin(phir)
    ai, bi = a - 1.0, b - 1.0                         # inner surface: 1 mm wall
    phri = math.acos((zc - 150.0) / bi)
    ri = ai * math.sin(phri)
    p += arc((ro + ri) / 2, 150.0, (ro - ri) / 2, 0, 180, 8)  # the rim
    for i in range(n + 1):
        ph = phri * (1 - i / n)
        p.append((ai * math.sin(ph), zc - bi * math.cos(ph)))
    return clean(p)


def tumbler_r_out(z):
    return 31.0 + 4.0 * z / 125.0


def beer_glass():
    p = [(0, 0), (29, 0)]
    p += arc(29.0, 2.0, 2.0, -90, 0, 4)               # rounded base edge
    for z in range(5, 125, 10):
        p.append((tumbler_r_out(z), z))
    ro, ri = tumbler_r_out(125), tumbler_r_out(125) - 2.0
    p += arc((ro + ri) / 2, 125.0, 1.0, 0, 180, 8)    # rim
    p += inner_wall(0.0)
    return clean(p)


def inner_wall(off):
    """Inner wall of the tumbler from the rim down to the axis, pushed out by off."""
    p = []
    for z in range(120, 9, -10):
        p.append((tumbler_r_out(z) - 2.0 + off, z))
    rc = tumbler_r_out(9) - 2.0 - 3.0                 # inner bottom corner, radius 3
    p += arc(rc, 9.0, 3.0 + off, 0, -90, 5)
    p.append((0, 6.0 - off))
    return p


def beer_liquid(level=95.0):
    off = 0.6                                         # the liquid overlaps the glass wall
    r_top = tumbler_r_out(level) - 2.0 + off
    p = [(0, level), (r_top, level)]
    p += [q for q in inner_wall(off) if q[1] < level]
    return clean(p)


def beer_foam(bottom=94.4, top=110.0):
    r = lambda z: tumbler_r_out(z) - 2.0 - 0.05
    p = [(0, bottom), (r(bottom), bottom), (r(top), top)]
    p += [(r(top) * math.cos(math.radians(t)), top + 3.0 * math.sin(math.radians(t)))
          for t in range(10, 91, 10)]
    return clean(p)


def mug_body():
    p = [(0, 0), (38, 0)]
    p += arc(38, 2, 2, -90, 0, 4)
    p += [(40, 93)]
    p += arc(38.5, 93.0, 1.5, 0, 180, 6)              # rim, wall 3 mm
    p += [(37, 10)]
    p += arc(33, 10, 4, 0, -90, 5)
    p += [(0, 6)]
    return clean(p)


def mug_handle(path):
    cx, cz, R, rt = 34.0, 50.0, 20.0, 5.0
    nu, nv = 32, 16
    a0, a1 = math.radians(-78), math.radians(78)
    verts, faces = [], []
    for i in range(nu + 1):
        ph = a0 + (a1 - a0) * i / nu
        c = (cx + R * math.cos(ph), 0.0, cz + R * math.sin(ph))
        e1 = (math.cos(ph), 0.0, math.sin(ph))        # outward in the arc plane
        e2 = (0.0, 1.0, 0.0)
        for j in range(nv):
            th = 2 * math.pi * j / nv
            verts.append(tuple(c[k] + rt * (math.cos(th) * e1[k] + math.sin(th) * e2[k])
                               for k in range(3)))
    for i in range(nu):
        for j in range(nv):
            a, b = i * nv + j, i * nv + (j + 1) % nv
            c, d = a + nv, b + nv
            faces += [(a, c, b), (b, c, d)]
    for end, i in ((0, 0), (1, nu)):
        ph = a0 + (a1 - a0) * i / nu
        verts.append((cx + R * math.cos(ph), 0.0, cz + R * math.sin(ph)))
        ci = len(verts) - 1
        for j in range(nv):
            a, b = i * nv + j, i * nv + (j + 1) % nv
            faces.append((ci, b, a) if end == 0 else (ci, a, b))
    # orient outward: positive signed volume
    vol = 0.0
    for f in faces:
        p0, p1, p2 = (verts[k] for k in f)
        vol += (p0[0] * (p1[1] * p2[2] - p1[2] * p2[1]) - p0[1] * (p1[0] * p2[2] - p1[2] * p2[0])
                + p0[2] * (p1[0] * p2[1] - p1[1] * p2[0]))
    if vol < 0:
        faces = [(f[0], f[2], f[1]) for f in faces]
    with open(path, "w") as fh:
        fh.write("ply\nformat ascii 1.0\ncomment vitrine mug handle (make-scenes.py)\n")
        fh.write("element vertex %d\nproperty float x\nproperty float y\nproperty float z\n" % len(verts))
        fh.write("element face %d\nproperty list uchar int vertex_indices\nend_header\n" % len(faces))
        for v in verts:
            fh.write("%.5f %.5f %.5f\n" % v)
        for f in faces:
            fh.write("3 %d %d %d\n" % f)


def write(name, desc, objects):
    doc = {"format": "vitrine-scene", "version": 1, "name": name, "description": desc,
           "objects": objects}
    txt = json.dumps(doc, indent=1)
    # keep each profile point on one line
    import re
    txt = re.sub(r"\[\s*(-?[\d.e-]+),\s*(-?[\d.e-]+)\s*\]", r"[\1, \2]", txt)
    with open(name + ".json", "w") as fh:
        fh.write(txt + "\n")


glass = {"type": "dielectric", "ior": 1.5}
write("glass-sphere", "Smooth clear glass sphere, n = 1.5, radius 40 mm, floating with its centre at z = 45 mm.",
      [{"name": "sphere", "shape": {"type": "sphere", "center": [0, 0, 45], "radius": 40},
        "material": glass}])
write("mirror-ball", "Polished metal ball, radius 40 mm, centre at z = 45 mm.",
      [{"name": "ball", "shape": {"type": "sphere", "center": [0, 0, 45], "radius": 40},
        "material": {"type": "mirror", "reflectance": [0.9, 0.88, 0.85]}}])
write("frosted", "Frosted (rough) glass sphere: GGX alpha 0.25, n = 1.5, radius 40 mm, centre at z = 45 mm.",
      [{"name": "sphere", "shape": {"type": "sphere", "center": [0, 0, 45], "radius": 40},
        "material": {"type": "dielectric", "ior": 1.5, "roughness": 0.25}}])
write("wine-glass", "Wine glass, 150 mm tall: foot, stem and a 1 mm thin-walled bowl as one solid of revolution.",
      [{"name": "glass", "shape": {"type": "revolve", "profile": wine_glass(), "smooth_angle_deg": 35},
        "material": {"type": "dielectric", "ior": 1.5, "absorption": [0.0004, 0.0002, 0.0004]}}])
write("beer", "Tumbler of beer: 2 mm glass walls (n = 1.5), amber liquid (n = 1.33) filled to 95 mm "
      "overlapping the glass wall (nested media: glass wins), white foam to 113 mm.",
      [{"name": "glass", "priority": 2,
        "shape": {"type": "revolve", "profile": beer_glass(), "smooth_angle_deg": 35},
        "material": {"type": "dielectric", "ior": 1.5, "absorption": [0.0004, 0.0002, 0.0004]}},
       {"name": "beer", "priority": 1,
        "shape": {"type": "revolve", "profile": beer_liquid(), "smooth_angle_deg": 35},
        "material": {"type": "dielectric", "ior": 1.33, "absorption": [0.009, 0.022, 0.06]}},
       {"name": "foam",
        "shape": {"type": "revolve", "profile": beer_foam(), "smooth_angle_deg": 35},
        "material": {"type": "diffuse", "albedo": [0.92, 0.9, 0.84]}}])
mug_handle("mug-handle.ply")
mug_mat = {"type": "diffuse", "albedo": [0.7, 0.18, 0.12], "coat_ior": 1.5, "coat_roughness": 0.12}
write("mug", "Glazed ceramic mug, 95 mm tall: red diffuse body under a glossy GGX coat; the handle is a PLY mesh.",
      [{"name": "body", "shape": {"type": "revolve", "profile": mug_body(), "smooth_angle_deg": 35},
        "material": mug_mat},
       {"name": "handle", "shape": {"type": "mesh", "ply": "mug-handle.ply"}, "material": mug_mat}])
