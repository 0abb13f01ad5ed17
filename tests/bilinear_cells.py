"""An all-cells ray/bilinear-patch solver, for tests: independent of the walk in
pom_gl.reference and of study.core.mesh (every ray against every cell, the smallest root
inside its cell wins)."""

from __future__ import annotations

import numpy as np

from study.core.camera import Camera


def bilinear_cells(depth: np.ndarray) -> tuple[np.ndarray, ...]:
    """(u0, u1, v0, v1, A, B, C, E), each (1, cells): the UV bounds of every cell of the
    grid of texel centers plus the border, and its bilinear D = A + B s + C r + E s r
    (s, r in [0, 1] across the cell; clamp to edge)."""
    h, w = depth.shape
    us = np.concatenate([[0.0], (np.arange(w) + 0.5) / w, [1.0]])
    vs = np.concatenate([[0.0], (np.arange(h) + 0.5) / h, [1.0]])
    iu = np.concatenate([[0], np.arange(w), [w - 1]])
    iv = np.concatenate([[0], np.arange(h), [h - 1]])
    cu, cv = np.meshgrid(np.arange(w + 1), np.arange(h + 1))
    cu, cv = cu.ravel()[None, :], cv.ravel()[None, :]
    c00 = depth[iv[cv], iu[cu]].astype(np.float64)
    c10 = depth[iv[cv], iu[cu + 1]].astype(np.float64)
    c01 = depth[iv[cv + 1], iu[cu]].astype(np.float64)
    c11 = depth[iv[cv + 1], iu[cu + 1]].astype(np.float64)
    return (us[cu], us[cu + 1], vs[cv], vs[cv + 1],
            c00, c10 - c00, c01 - c00, c00 - c10 - c01 + c11)


def exact_bilinear_hits(depth: np.ndarray, depth_scale: float, camera: Camera):
    """Exact first hit of each pixel-center ray with the bilinear clamp-to-edge surface,
    independently of study.core.mesh: per cell of the grid (texel centers plus the border) the
    surface is z = -K (A + B s + C r + E s r) with s, r linear along the ray, so
    ray z - surface z is a quadratic in t; the smallest root inside its cell wins.
    Returns coverage, uv, t (as truth buffers) and |d(gap)/dt| at the hit."""
    k = depth_scale  # patch size 1
    o, d = camera.primary_rays()
    o, d = o.reshape(-1, 1, 3), d.reshape(-1, 1, 3)
    u0, u1, v0, v1, a_, b_, c_, e_ = bilinear_cells(depth)
    # s(t) = s0 + s1 t, r(t) = r0 + r1 t (u = x + 1/2)
    s0 = (o[..., 0] + 0.5 - u0) / (u1 - u0)
    s1 = d[..., 0] / (u1 - u0)
    r0 = (o[..., 1] + 0.5 - v0) / (v1 - v0)
    r1 = d[..., 1] / (v1 - v0)
    qa = k * e_ * s1 * r1
    qb = d[..., 2] + k * (b_ * s1 + c_ * r1 + e_ * (s0 * r1 + s1 * r0))
    qc = o[..., 2] + k * (a_ + b_ * s0 + c_ * r0 + e_ * s0 * r0)
    disc = qb * qb - 4 * qa * qc
    ok = disc >= 0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    q = -0.5 * (qb + np.where(qb >= 0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.stack([np.where(np.abs(qa) > 1e-14, q / qa, np.inf),
                          np.where(q != 0, qc / q, np.inf)])
    eps = 1e-9
    s_at = s0[None] + s1[None] * roots
    r_at = r0[None] + r1[None] * roots
    valid = (ok[None] & np.isfinite(roots) & (roots > 0) & (s_at >= -eps) & (s_at <= 1 + eps)
             & (r_at >= -eps) & (r_at <= 1 + eps))
    roots = np.where(valid, roots, np.inf).min(axis=0)  # (P, cells)
    cell = np.argmin(roots, axis=1)
    t = roots[np.arange(roots.shape[0]), cell]
    hit = np.isfinite(t)
    t = np.where(hit, t, 0.0)
    pick = (np.arange(roots.shape[0]), cell)
    s_h = s0[pick] + s1[pick] * t
    r_h = r0[pick] + r1[pick] * t
    # upward normal of z = -K D(u, v): (K dD/du, K dD/dv, 1); front side iff n . d < 0
    dd_du = (b_[0, cell] + e_[0, cell] * r_h) / (u1 - u0)[0, cell]
    dd_dv = (c_[0, cell] + e_[0, cell] * s_h) / (v1 - v0)[0, cell]
    dflat = d[:, 0, :]
    front = (k * dd_du * dflat[:, 0] + k * dd_dv * dflat[:, 1] + dflat[:, 2]) < 0
    p = o[:, 0, :] + t[:, None] * dflat
    slope = np.abs(2 * qa[pick] * t + qb[pick])
    shape = (camera.height, camera.width)
    return {
        "coverage": (hit & front).reshape(shape),
        "uv": (p[:, :2] + 0.5).reshape(shape + (2,)),
        "t": t.reshape(shape),
        "gap_rate": slope.reshape(shape),
        "dxy": np.linalg.norm(dflat[:, :2], axis=1).reshape(shape),
    }
