"""A numpy port of MaterialX's reference noise (libraries/stdlib/genglsl/lib/mx_noise.glsl,
as the `materialx` package ships it), written from the GLSL line by line and vectorised
over sample points: the oracle the core's noise ops are compared with."""

from __future__ import annotations

import numpy as np

U = np.uint32


def _rotl(x, k):
    return (x << U(k)) | (x >> U(32 - k))


def _bjmix(a, b, c):
    a = a - c; a = a ^ _rotl(c, 4); c = c + b  # noqa: E702
    b = b - a; b = b ^ _rotl(a, 6); a = a + c  # noqa: E702
    c = c - b; c = c ^ _rotl(b, 8); b = b + a  # noqa: E702
    a = a - c; a = a ^ _rotl(c, 16); c = c + b  # noqa: E702
    b = b - a; b = b ^ _rotl(a, 19); a = a + c  # noqa: E702
    c = c - b; c = c ^ _rotl(b, 4); b = b + a  # noqa: E702
    return a, b, c


def _bjfinal(a, b, c):
    c = c ^ b; c = c - _rotl(b, 14)  # noqa: E702
    a = a ^ c; a = a - _rotl(c, 11)  # noqa: E702
    b = b ^ a; b = b - _rotl(a, 25)  # noqa: E702
    c = c ^ b; c = c - _rotl(b, 16)  # noqa: E702
    a = a ^ c; a = a - _rotl(c, 4)  # noqa: E702
    b = b ^ a; b = b - _rotl(a, 14)  # noqa: E702
    c = c ^ b; c = c - _rotl(b, 24)  # noqa: E702
    return c


def _seed(n):
    return np.uint32((0xdeadbeef + (n << 2) + 13) & 0xffffffff)


def hash_int(*xs):
    xs = [np.asarray(x).astype(np.int64).astype(np.uint32) for x in xs]
    shape = np.broadcast(*xs).shape
    a = np.full(shape, _seed(len(xs)), U)
    b, c = a.copy(), a.copy()
    with np.errstate(over="ignore"):
        a = a + xs[0]
        if len(xs) > 1:
            b = b + xs[1]
        if len(xs) > 2:
            c = c + xs[2]
        if len(xs) > 3:
            a, b, c = _bjmix(a, b, c)
            a = a + xs[3]
        return _bjfinal(a, b, c)


def bits_to_01(bits):
    return (bits.astype(np.float32) / np.float32(0xffffffff)).astype(np.float32)


def fade(t):
    return t * t * t * (t * (t * 6 - 15) + 10)


def _gradient2(h, x, y):
    h = h & U(7)
    u = np.where(h < 4, x, y)
    v = 2.0 * np.where(h < 4, y, x)
    return np.where(h & 1, -u, u) + np.where(h & 2, -v, v)


def _gradient3(h, x, y, z):
    h = h & U(15)
    u = np.where(h < 8, x, y)
    v = np.where(h < 4, y, np.where((h == 12) | (h == 14), x, z))
    return np.where(h & 1, -u, u) + np.where(h & 2, -v, v)


def _channel(h, channel):
    return h if channel is None else (h >> U(8 * channel)) & U(0xFF)


def perlin2(p, channel=None):
    """mx_perlin_noise_float(vec2) (channel None) or component `channel` of _vec3."""
    p = np.asarray(p, np.float32)
    X, Y = np.floor(p[:, 0]), np.floor(p[:, 1])
    fx, fy = p[:, 0] - X, p[:, 1] - Y
    X, Y = X.astype(np.int64), Y.astype(np.int64)
    g = [_gradient2(_channel(hash_int(X + i, Y + j), channel), fx - i, fy - j)
         for j in (0, 1) for i in (0, 1)]
    s, t = fade(fx), fade(fy)
    r = (1 - t) * (g[0] * (1 - s) + g[1] * s) + t * (g[2] * (1 - s) + g[3] * s)
    return 0.6616 * r


def perlin3(p, channel=None):
    p = np.asarray(p, np.float32)
    F = np.floor(p)
    f = p - F
    X, Y, Z = (F[:, k].astype(np.int64) for k in range(3))
    v = [_gradient3(_channel(hash_int(X + i, Y + j, Z + k), channel), f[:, 0] - i, f[:, 1] - j,
                    f[:, 2] - k) for k in (0, 1) for j in (0, 1) for i in (0, 1)]
    s, t, r = fade(f[:, 0]), fade(f[:, 1]), fade(f[:, 2])
    lo = (1 - t) * (v[0] * (1 - s) + v[1] * s) + t * (v[2] * (1 - s) + v[3] * s)
    hi = (1 - t) * (v[4] * (1 - s) + v[5] * s) + t * (v[6] * (1 - s) + v[7] * s)
    return 0.9820 * ((1 - r) * lo + r * hi)


def noise(p, three_d: bool, width: int):
    """mx_noise{2,3}d_<type> before amplitude and pivot."""
    f = perlin3 if three_d else perlin2
    if width == 1:
        return f(p)[:, None]
    out = [f(p, c) for c in range(3)]
    if width == 4:
        shift = np.array([19, 73, 29][: p.shape[1]], np.float32)
        out.append(f(p + shift))
    return np.stack(out[:width] if width < 4 else out, axis=1)


def fractal(p, three_d: bool, width: int, octaves: int, lacunarity: float, diminish: float):
    f = perlin3 if three_d else perlin2

    def total(q, channel):
        r, a = np.zeros(len(q), np.float32), 1.0
        for _ in range(octaves):
            r = r + a * f(q, channel)
            a *= diminish
            q = q * np.float32(lacunarity)
        return r

    shift = np.array([19, 193, 17][: p.shape[1]], np.float32)
    if width == 1:
        return total(p, None)[:, None]
    if width == 2:
        return np.stack([total(p, None), total(p + shift, None)], axis=1)
    out = [total(p, c) for c in range(3)]
    if width == 4:
        out.append(total(p + shift, None))
    return np.stack(out, axis=1)


def cell_float(p):
    i = np.floor(np.asarray(p, np.float32)).astype(np.int64)
    return bits_to_01(hash_int(*[i[:, k] for k in range(i.shape[1])]))


def cell_vec3(p):
    i = np.floor(np.asarray(p, np.float32)).astype(np.int64)
    if i.shape[1] == 2:
        return np.stack([bits_to_01(hash_int(i[:, 0], i[:, 1], np.full(len(i), c))) for c in range(3)],
                        axis=1)
    a = np.full(len(i), _seed(4), U)
    b, c = a.copy(), a.copy()
    with np.errstate(over="ignore"):
        a = a + i[:, 0].astype(np.uint32)
        b = b + i[:, 1].astype(np.uint32)
        c = c + i[:, 2].astype(np.uint32)
        a, b, c = _bjmix(a, b, c)
        return np.stack([bits_to_01(_bjfinal(a + U(k), b, c)) for k in range(3)], axis=1)


def worley(p, width: int, jitter: float, style: int = 0):
    """mx_worley_noise_* with metric 0 (Euclidean), 2-D or 3-D by p's columns."""
    p = np.asarray(p, np.float32)
    d = p.shape[1]
    F = np.floor(p)
    local = p - F
    Fi = F.astype(np.int64)
    best = np.full((len(p), 3), 1e6, np.float32)
    minpos = np.zeros_like(p)
    offsets = [(x, y) for x in (-1, 0, 1) for y in (-1, 0, 1)] if d == 2 else \
        [(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)]
    for o in offsets:
        o = np.array(o, np.float32)
        off = cell_vec3(Fi + o.astype(np.int64))[:, :d]
        off = (off - 0.5) * jitter + 0.5
        diff = o + off - local
        dist = np.sum(diff * diff, axis=1)
        first = dist < best[:, 0]
        second = ~first & (dist < best[:, 1])
        third = ~first & ~second & (dist < best[:, 2])
        best[:, 2] = np.where(first | second, best[:, 1], np.where(third, dist, best[:, 2]))
        best[:, 1] = np.where(first, best[:, 0], np.where(second, dist, best[:, 1]))
        best[:, 0] = np.where(first, dist, best[:, 0])
        minpos = np.where(first[:, None], diff, minpos)
    if style == 1:
        q = minpos + p
        return cell_float(q)[:, None] if width == 1 else cell_vec3(q)[:, :width]
    return np.sqrt(best[:, :width])
