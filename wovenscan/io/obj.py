"""Wavefront OBJ (+ MTL + texture image).

``v x y z [r g b]`` vertices (optional per-vertex colours), ``vn`` normals, ``vt`` texture
coordinates, ``f`` polygons (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``, negative indices),
fan-triangulated. When the file names an MTL library whose material has a diffuse texture
(``map_Kd``), per-vertex colours are sampled from the image with OpenCV (bilinear,
``cv2.remap``) at each vertex's texture coordinate. A missing MTL or texture file gives a
warning and no colours.
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from .ply import _TokenLines, ascii_floats
from .registry import FORMATS, RawScan


def _floats(rows: list, path, what: str, width: tuple) -> np.ndarray:
    """Numbers of ``rows`` (text lines without their keyword) as an ``(n, w)`` array, ``w``
    the smallest count of numbers on a line."""
    if not rows:
        return np.zeros((0, width[0]))
    body = "\n".join(rows).encode("utf-8", "replace")
    vals = ascii_floats(body, path, f"OBJ {what} data")
    lines = _TokenLines(body)
    ntok = lines.ntok
    if ntok.size != len(rows):  # a keyword line without numbers
        raise FormatError(f"{path}: OBJ {what} lines need at least {width[0]} numbers, got 0")
    w = int(ntok.min())
    if w < width[0]:
        raise FormatError(f"{path}: OBJ {what} lines need at least {width[0]} numbers, got {w}")
    if np.all(ntok == w):
        return vals.reshape(len(rows), w)
    return vals[lines.first[:, None] + np.arange(w)]


def _parse_mtl(mtl_path: Path) -> dict:
    """material name -> texture path (map_Kd)."""
    textures, current = {}, None
    for raw in mtl_path.read_text(encoding="utf-8", errors="replace").splitlines():
        words = raw.strip().split(None, 1)
        if not words:
            continue
        if words[0] == "newmtl" and len(words) > 1:
            current = words[1].strip()
        elif words[0] == "map_Kd" and current is not None and len(words) > 1:
            # options like "-s 1 1 1 file.png": the file name is the last word
            textures[current] = words[1].split()[-1]
    return textures


def sample_texture(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear colour lookup with OpenCV.

    Parameters
    ----------
    image : (h, w, 3) uint8 or uint16, BGR (as read by ``cv2.imread``)
    uv : (n, 2) float
        Texture coordinates, origin at the image's bottom left (OBJ convention), wrapped
        into [0, 1).

    Returns
    -------
    colors : (n, 3) float
        RGB in [0, 1].
    """
    import cv2

    h, w = image.shape[:2]
    u = np.mod(uv[:, 0], 1.0) if np.any((uv[:, 0] < 0) | (uv[:, 0] > 1)) else uv[:, 0]
    v = np.mod(uv[:, 1], 1.0) if np.any((uv[:, 1] < 0) | (uv[:, 1] > 1)) else uv[:, 1]
    mx = (u * (w - 1)).astype(np.float32).reshape(-1, 1)
    my = ((1.0 - v) * (h - 1)).astype(np.float32).reshape(-1, 1)
    img = image if image.ndim == 3 else np.repeat(image[:, :, None], 3, axis=2)
    img = img[:, :, :3]
    out = cv2.remap(img, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    out = out.reshape(-1, 3)[:, ::-1].astype(np.float64)
    return out / float(np.iinfo(image.dtype).max if np.issubdtype(image.dtype, np.integer) else 1.0)


def _face_indices(flat: list, counts: np.ndarray, face_lines, path):
    """Vertex / texture / normal index of every face corner (0 where absent; 1-based or
    negative as in the file). ``flat``: corner strings of all faces, ``counts``: corners
    per face."""
    if not flat:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    joined = " ".join(flat)
    n = len(flat)
    try:
        if "/" not in joined:
            vi = np.array(flat, dtype=np.int64)
            return vi, np.zeros(n, np.int64), np.zeros(n, np.int64)
        per_corner = set(map(str.count, flat, itertools.repeat("/")))
        if len(per_corner) == 1 and per_corner <= {1, 2}:
            k = per_corner.pop() + 1
            # empty fields ("1//3", "1/2/") become 0, then every corner is k numbers
            filled = re.sub(r"/(?=\s|$)", "/0", joined.replace("//", "/0/"))
            toks = filled.replace("/", " ").split()
            if len(toks) == n * k:
                a = np.array(toks, dtype=np.int64).reshape(n, k)
                vt = a[:, 1]
                vn = a[:, 2] if k == 3 else np.zeros(n, np.int64)
                return a[:, 0], vt, vn
    except (ValueError, OverflowError):
        pass
    # irregular: corner by corner, for a precise message
    fv, ft, fn = [], [], []
    ends = np.cumsum(counts)
    for end, cnt, lineno in zip(ends.tolist(), counts.tolist(), face_lines):
        corners = flat[end - cnt:end]
        try:
            for c in corners:
                parts = c.split("/")
                fv.append(int(parts[0]))
                ft.append(int(parts[1]) if len(parts) > 1 and parts[1] else 0)
                fn.append(int(parts[2]) if len(parts) > 2 and parts[2] else 0)
        except (ValueError, OverflowError):
            raise FormatError(f"{path}: line {lineno}: bad face (its vertex indices must be "
                              f"integers)") from None
    return np.array(fv, np.int64), np.array(ft, np.int64), np.array(fn, np.int64)


def read_obj(path, **_options) -> RawScan:
    path = Path(path)
    text = path.read_bytes().decode("utf-8-sig", errors="replace")  # a BOM is not data
    m = re.search(r"^# unit[ \t]+(\S+)", text, re.MULTILINE)
    unit = m.group(1) if m else None
    warns = []
    lines = text.replace("\t", " ").splitlines()
    if "#" in text:
        lines = [ln if "#" not in ln else ln[:ln.index("#")] for ln in lines]
    lines = [ln.strip() for ln in lines]
    v = [ln[2:] for ln in lines if ln[:2] == "v "]
    vt = [ln[3:] for ln in lines if ln[:3] == "vt "]
    vn = [ln[3:] for ln in lines if ln[:3] == "vn "]
    mtllibs = [ln[7:].strip() for ln in lines if ln[:7] == "mtllib "]
    face_v, face_t, face_n, face_len, face_mat = _face_records(lines, path, warns)
    V = _floats(v, path, "vertex", (3,))
    if V.shape[0] == 0:
        return RawScan(points=np.zeros((0, 3)), unit=unit, warnings=warns)
    pts = V[:, :3]
    n = len(pts)
    colors = None
    if V.shape[1] >= 6:
        colors = V[:, 3:6]
        if colors.max() > 1.0:
            colors = colors / 255.0
    normals_src = _floats(vn, path, "normal", (3,))[:, :3] if vn else None
    uv_src = _floats(vt, path, "texture coordinate", (2,))[:, :2] if vt else None
    faces = None
    normals = None
    corner_v = np.array(face_v, dtype=np.int64)
    if corner_v.size:
        corner_v, faces = _triangulated(corner_v, face_v, face_len, n, path)
        if normals_src is not None:
            normals = _vertex_normals_from_corners(face_n, normals_src, corner_v, n)
        if mtllibs:
            colors_t = _texture_colors(path, mtllibs, face_mat, face_len, face_t, corner_v, uv_src, n, warns)
            if colors_t is not None:
                colors = colors_t
    elif len(vn) == n and n:
        normals = normals_src
    return RawScan(points=pts, faces=faces, normals=normals, colors=colors, unit=unit, warnings=warns)


def _face_records(lines: list, path, warns: list):
    """Corner vertex/texture/normal indices of the faces (those with fewer than 3
    vertices dropped, with a warning), each face's corner count and material."""
    f_idx = [i for i, ln in enumerate(lines) if ln[:2] == "f " or ln == "f"]
    u_idx = [i for i, ln in enumerate(lines) if ln[:7] == "usemtl " or ln == "usemtl"]
    f_text = [lines[i][2:] for i in f_idx]
    flat = "\n".join(f_text).split()
    counts = np.fromiter(map(len, map(str.split, f_text)), dtype=np.int64, count=len(f_text))
    small = counts < 3
    if small.any():
        for i in np.flatnonzero(small)[:5]:
            warns.append(f"{path}: line {f_idx[i] + 1}: face with fewer than 3 vertices ignored")
        if small.sum() > 5:
            warns.append(f"{path}: {int(small.sum())} faces with fewer than 3 vertices ignored in all")
        keep = np.repeat(~small, counts)
        flat = [c for c, k in zip(flat, keep.tolist()) if k]
        f_idx = [i for i, sm in zip(f_idx, small.tolist()) if not sm]
        counts = counts[~small]
    if u_idx:
        names = [lines[i][7:].strip() for i in u_idx]
        which = np.searchsorted(np.array(u_idx), np.array(f_idx, dtype=np.int64)) - 1
        face_mat = [names[j] if j >= 0 else None for j in which.tolist()]
    else:
        face_mat = [None] * len(f_idx)
    face_v, face_t, face_n = _face_indices(flat, counts, [i + 1 for i in f_idx], path)
    return face_v, face_t, face_n, counts.tolist(), face_mat


def _triangulated(corner_v, face_v, face_len, n: int, path):
    """0-based corner vertices (negative OBJ indices count from the end) and the faces
    fan-triangulated; refused where an index is out of range."""
    # negative = relative to the end; 1-based otherwise
    corner_v = np.where(corner_v < 0, n + corner_v, corner_v - 1)
    lens = np.array(face_len, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
    ntri = lens - 2
    first = np.repeat(starts, ntri)
    local = np.arange(ntri.sum()) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    faces = np.stack([corner_v[first], corner_v[first + local + 1], corner_v[first + local + 2]], 1)
    bad = (corner_v < 0) | (corner_v >= n)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        face = int(np.searchsorted(np.cumsum(lens), i, side="right"))
        raise ScanIOError(f"{path}: face {face} has a vertex index out of range "
                          f"(index {face_v[i]}, {n} vertices)")
    return corner_v, faces


def _vertex_normals_from_corners(face_n, normals_src, corner_v, n: int):
    """Per-vertex normals from the faces' corner normals, or None where a vertex has none."""
    cn = np.array(face_n, dtype=np.int64)
    cn = np.where(cn < 0, len(normals_src) + cn, cn - 1)
    ok = (cn >= 0) & (cn < len(normals_src)) & (np.array(face_n) != 0)
    if len(normals_src) == n and np.array_equal(cn, corner_v):
        return normals_src
    if ok.any():
        normals = np.zeros((n, 3))
        normals[corner_v[ok]] = normals_src[cn[ok]]
        seen = np.zeros(n, bool)
        seen[corner_v[ok]] = True
        if not seen.all():
            normals = None
        return normals
    return None


def _texture_colors(path, mtllibs, face_mat, face_len, face_t, corner_v, uv_src, n, warns):
    import cv2

    textures = {}
    for lib in mtllibs:
        mp = path.parent / lib
        if not mp.is_file():
            warns.append(f"{path}: material library {lib!r} not found; no colours")
            continue
        for mat, tex in _parse_mtl(mp).items():
            textures[mat] = mp.parent / tex
    mats = [m for m in dict.fromkeys(face_mat) if m in textures]
    if not mats:
        return None
    if uv_src is None:
        warns.append(f"{path}: material has a texture but the OBJ has no texture coordinates; no colours")
        return None
    lens = np.array(face_len, dtype=np.int64)
    corner_mat = np.repeat(np.array([str(m) for m in face_mat], dtype=object), lens)
    ct = np.array(face_t, dtype=np.int64)
    ct = np.where(ct < 0, len(uv_src) + ct, ct - 1)
    colors = np.zeros((n, 3))
    have = np.zeros(n, bool)
    for mat in mats:
        tex = textures[mat]
        if not tex.is_file():
            warns.append(f"{path}: texture {tex.name!r} of material {mat!r} not found ({tex}); no colours")
            return None
        img = cv2.imread(str(tex), cv2.IMREAD_UNCHANGED)
        if img is None or img.size == 0:
            warns.append(f"{path}: texture {tex.name!r} of material {mat!r} cannot be read; no colours")
            return None
        sel = (corner_mat == mat) & (ct >= 0) & (ct < len(uv_src))
        if not sel.any():
            continue
        vid, tid = corner_v[sel], ct[sel]
        # first texture coordinate seen for each vertex (seams: any one of them)
        uniq, first = np.unique(vid, return_index=True)
        colors[uniq] = sample_texture(img, uv_src[tid[first]])
        have[uniq] = True
    if not have.any():
        return None
    if not have.all():
        warns.append(f"{path}: {int((~have).sum())} vertices have no texture coordinate; colour set to 0")
    return colors


def write_obj(scan, path, *, digits: int = 17, file_unit: str = "mm") -> None:
    f = f"%.{int(digits)}g"
    import io

    buf = io.StringIO()
    buf.write(f"# written by wovenscan\n# unit {file_unit}\n")
    if scan.colors is not None:
        np.savetxt(buf, np.column_stack([scan.points, scan.colors]), fmt=["v " + f] + [f] * 5)
    else:
        np.savetxt(buf, scan.points, fmt=["v " + f, f, f])
    if scan.normals is not None:
        np.savetxt(buf, scan.normals, fmt=["vn " + f, f, f])
    if scan.faces is not None:
        if scan.normals is not None:
            np.savetxt(buf, np.repeat(scan.faces + 1, 2, axis=1), fmt="f %d//%d %d//%d %d//%d")
        else:
            np.savetxt(buf, scan.faces + 1, fmt="f %d %d %d")
    with open(path, "w", encoding="ascii") as fh:
        fh.write(buf.getvalue())


FORMATS.register("obj", [".obj"], reader=read_obj, writer=write_obj,
                 description="Wavefront OBJ (+ MTL texture: per-vertex colours sampled with OpenCV)")
