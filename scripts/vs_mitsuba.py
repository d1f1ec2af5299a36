#!/usr/bin/env python3
"""Time-to-error of polylight against Mitsuba 3 (issue #13 §3).

    scripts/vs_mitsuba.py SCENE.toml [-o DIR] [--width 320 --height 180]
        [--ref-spp 4096] [--mi-spp 16,64,256,1024,4096] [--orders 4,8,16]
        [--methods bspvt,wang,ratio,hybrid] [--shadow-rays 4,16] [--mis] [--oidn] [--shadings vertex,pixel]
        [--threads 1]
    scripts/vs_mitsuba.py SCENE.toml --agree [--ref-spp 1024 --agree-mi-spp 1024]

The script runs in its own virtual environment,
${POLYLIGHT_CI_CACHE:-~/.cache/polylight-ci}/mitsuba-venv, which it creates
on first use from scripts/requirements-mitsuba.txt (pinned mitsuba, drjit,
numpy, OpenEXR) and re-executes itself in. Dr.Jit's LLVM backend needs
libLLVM 19 (Debian 12: `apt-get install libllvm19`): LLVM 14 is refused and
15/16 abort on Mitsuba's kernels. When Mitsuba cannot be installed or LLVM 19
is missing the script prints why and exits with status 77 (a skip).

What it does:

1. `polylight export SCENE -o DIR/export` (at --width x --height): the meshes
   as polylight loaded them (PLY with polylight's final vertex normals), the
   camera, the lights and the resolved materials (`scene.json`), and
   `scene.toml`, the same scene with absolute paths at that resolution, which
   every polylight render below uses.
2. The Mitsuba scene, from those files only: `ply` shapes with the exported
   normals (Mitsuba's shading normals); each light a triangle fan
   (v0, vk, vk+1) with an `area` emitter, emitting along (v1-v0)x(v2-v0) as in
   polylight (a two-sided light gets a second, reversed fan); a `perspective`
   sensor (fov_axis y, look_at; checked: its pixel-centre rays equal
   polylight's camera.rs rays); the `direct` integrator with
   emitter_samples=1, bsdf_samples=0 (light sampling only, like polylight's
   reference) and hide_emitters=True (camera rays pass through lights, which
   are not geometry in polylight); the `box` reconstruction filter (radius
   0.5 px: a pixel is the average of the radiance over its square), which is
   polylight's `--pixel-filter box` (film.rs: weight 1 for |offset| <= 1/2 per
   axis). Materials: lambert -> `diffuse`; ggx and ngan -> Python mi.BSDF
   subclasses evaluating polylight's formulas (ggx.rs, ngan.rs) with Dr.Jit
   operations, checked against `polylight brdf eval` at many directions.
3. The reference: `polylight render --method reference` at --ref-spp with
   seeds 0 and 1 (box filter, one thread), averaged; its noise from the two
   seeds. polylight's shadow rays stop at the sampled light point (its
   default, physical visibility), as Mitsuba's do; lights block nothing in
   polylight, while Mitsuba's emitter meshes block rays: the two agree when
   no light lies between a point and another light, as in every scene here.
4. polylight's SH methods after `polylight precompute` (with `--refine`
   given: `precompute --refine`, so they shade the refined shading mesh,
   which lies on the same surface; timed separately, as is the BRDF
   projection): each method x order x shading renders once for
   the image and times --timed-frames more frames from an emptied light cache
   (light step + view step + gather; median wall and CPU seconds).
5. Mitsuba `mi.render` at each --mi-spp (one thread: dr.set_thread_count),
   rendered twice with different seeds (the first also warms the JIT kernel
   cache); the second is timed (process CPU seconds); the pair gives
   Mitsuba's own noise.
6. The table: per polylight method its frame time and relative RMSE against
   the reference, and the Mitsuba spp and CPU time that reach the same error
   (log-log interpolation of the sweep; errors of both sides have the
   reference's own noise removed in quadrature), and the speed-up.
   `report.json` and `report.md` in DIR.

--agree (the test, scripts/test_mitsuba.sh): steps 1-3 at the scene's own
resolution plus Mitsuba at --agree-mi-spp with two seeds; passes when the
relative RMSE between the two renderers' means is at most AGREE_FACTOR times
the value their noise alone explains, sqrt(s_pl^2 + s_mi^2) (noise of the
means, each from its seed pair), and every BSDF check passes.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REQUIREMENTS = ROOT / "scripts" / "requirements-mitsuba.txt"
# Exit status for "cannot run here" (Mitsuba not installable, no LLVM 19).
SKIP_EXIT = 77
LLVM19 = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"

# The BSDF ports run in float32, polylight in float64: the largest relative
# difference seen over the checked directions (cosines >= BSDF_MIN_COS) is
# ~1e-4 (the Beckmann exponential and the Fresnel term near grazing); 1e-3
# leaves a margin and still catches any wrong term (a missing factor or a
# swapped wi/wo gives >= 1e-2).
BSDF_MAX_REL_ERR = 1e-3
# Values below this (absolute, in 1/sr) are compared absolutely.
BSDF_ABS_FLOOR = 1e-6
# Directions closer to the horizon than this cosine are not checked: float32
# rounding of cos θ itself is ~1e-7 relative to 1, i.e. 1e-4 relative at 1e-3.
BSDF_MIN_COS = 1e-2
# Random direction pairs per material, plus the same number near the mirror
# direction (the specular peak).
BSDF_PAIRS = 20000
# MERL nearest lookup: the fraction of pairs allowed to land in a neighbouring
# cell (float32 angles next to a cell boundary; the cells are 0.5-1 degree
# wide, float32 angle rounding ~1e-7 rad, so ~1e-5 of random pairs).
MERL_MAX_BOUNDARY_FRACTION = 1e-3
# Largest angle between Mitsuba's and polylight's pixel-centre rays: float32
# rounding is ~1e-5 degrees; a mirrored or shifted camera is off by >= a
# pixel (0.1-1 degree).
CAMERA_MAX_ANGLE_DEG = 1e-3
# --agree: the measured mi-vs-pl relative RMSE may exceed the value their
# noise explains by this factor. With hundreds of pixels the estimate of the
# noise is good to a few per cent, so an unbiased pair gives ~1.0; a bias of
# the size of the noise gives sqrt(2).
AGREE_FACTOR = 1.5
# Mitsuba's LLVM variants hash the seed; distinct seeds for the sweep's pair.
SEED_WARM, SEED_TIMED, SEED_REF = 1000, 2000, 3000


def cache_root() -> Path:
    return Path(os.environ.get("POLYLIGHT_CI_CACHE", "~/.cache/polylight-ci")).expanduser()


def skip(msg: str):
    print(f"vs_mitsuba: SKIP: {msg}", file=sys.stderr)
    sys.exit(SKIP_EXIT)


def ensure_venv():
    """Re-executes this script in the pinned venv (created if needed)."""
    venv = cache_root() / "mitsuba-venv"
    py = venv / "bin" / "python"
    if Path(sys.prefix).resolve() == venv.resolve():
        return
    marker = venv / "polylight-requirements.txt"
    want = REQUIREMENTS.read_text()
    if not (py.exists() and marker.exists() and marker.read_text() == want):
        print(f"vs_mitsuba: installing {REQUIREMENTS.name} into {venv}", file=sys.stderr)
        try:
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
            subprocess.run([str(py), "-m", "pip", "install", "-q", "-r", str(REQUIREMENTS)], check=True)
        except (subprocess.CalledProcessError, OSError) as e:
            skip(f"cannot install Mitsuba into {venv} ({e})")
        marker.write_text(want)
    os.execv(str(py), [str(py), str(Path(__file__).resolve()), *sys.argv[1:]])


# Imported in main(), after the venv and DRJIT_LIBLLVM_PATH are set up.
np = dr = mi = None


def setup_mitsuba(variant: str, threads: int):
    global np, dr, mi
    if variant.startswith("llvm"):
        if "DRJIT_LIBLLVM_PATH" not in os.environ:
            if not os.path.exists(LLVM19):
                skip(f"{LLVM19} is missing (Dr.Jit's LLVM backend needs LLVM 19: apt-get install libllvm19)")
            os.environ["DRJIT_LIBLLVM_PATH"] = LLVM19
    os.environ.setdefault("DRJIT_CACHE_DIR", str(cache_root() / "drjit-cache"))
    Path(os.environ["DRJIT_CACHE_DIR"]).mkdir(parents=True, exist_ok=True)
    import numpy as _np
    import drjit as _dr
    import mitsuba as _mi
    np, dr, mi = _np, _dr, _mi
    try:
        mi.set_variant(variant)
    except Exception as e:  # noqa: BLE001 - Mitsuba raises plain exceptions
        skip(f"Mitsuba variant {variant} unavailable: {e}")
    dr.set_thread_count(threads)


# ------------------------------------------------------------------ BSDFs
# Each model: f(wo_view, wi_light) -> mi.Color3f, f_r WITHOUT the cosine,
# for directions above the horizon, in the local frame (z = normal), exactly
# the formulas of crates/polylight-core/src/brdf/{ggx,ngan}.rs.

def ggx_model(p: dict):
    """ggx.rs: F(wi.h) D(h) G2(wo, wi) / (4 cos θo cos θi), GGX D, the
    height-correlated Smith G2 = 1/(1 + Λ(wo) + Λ(wi)), Schlick or exact
    conductor Fresnel."""
    alpha = float(p["alpha"])
    a2 = alpha * alpha

    def lam(z):
        z2 = z * z
        tan2 = dr.maximum(1.0 - z2, 0.0) / z2
        return 0.5 * (dr.sqrt(1.0 + a2 * tan2) - 1.0)

    def conductor(c, eta, k):
        # (|r_s|^2 + |r_p|^2)/2 for the complex index eta + ik (ggx.rs).
        sin2 = 1.0 - c * c
        e2r, e2i = eta * eta - k * k, 2.0 * eta * k
        d = e2r * e2r + e2i * e2i
        zr, zi = 1.0 - sin2 * e2r / d, sin2 * e2i / d  # 1 - sin2/eta^2
        r = dr.sqrt(zr * zr + zi * zi)
        ctr = dr.sqrt(dr.maximum((r + zr) * 0.5, 0.0))
        cti = dr.mulsign(dr.sqrt(dr.maximum((r - zr) * 0.5, 0.0)), zi)
        ar, ai = eta * ctr - k * cti, eta * cti + k * ctr  # eta * cos_t

        def n2ratio(nr, ni, dr_, di):
            return (nr * nr + ni * ni) / (dr_ * dr_ + di * di)

        rs = n2ratio(c - ar, -ai, c + ar, ai)
        rp = n2ratio(eta * c - ctr, k * c - cti, eta * c + ctr, k * c + cti)
        return 0.5 * (rs + rp)

    def f(wo, wi):
        h = dr.normalize(wo + wi)
        t = h.z * h.z * (a2 - 1.0) + 1.0
        d = dr.select(h.z > 0.0, a2 / (math.pi * t * t), 0.0)
        g2 = 1.0 / (1.0 + lam(wo.z) + lam(wi.z))
        s = d * g2 / (4.0 * wo.z * wi.z)
        c = dr.clip(dr.dot(wi, h), 0.0, 1.0)
        if p["fresnel"] == "schlick":
            q = dr.power(1.0 - c, 5)
            f0 = p["f0"]
            return mi.Color3f(*[(f0[i] + (1.0 - f0[i]) * q) * s for i in range(3)])
        return mi.Color3f(*[conductor(c, p["eta"][i], p["k"][i]) * s for i in range(3)])

    return f


# ngan.rs guards cos θd with max(., 1e-300), which is 0 in float32.
COS_D_FLOOR_F32 = 1e-30


def ngan_model(p: dict):
    """ngan.rs: channel_scale (ρd/π + ρs F(θd) D(θh) G / (4π cos θi cos θo)),
    Beckmann D = exp(-tan²θh/m²)/(m² cos⁴θh), G = min(1, 2 cos θh cos θo /
    cos θd, 2 cos θh cos θi / cos θd), unpolarised dielectric Fresnel at
    cos θd = wi.h with η = (1 + √F0)/(1 − √F0)."""
    rho_d, rho_s, scale = p["rho_d"], p["rho_s"], p["channel_scale"]
    m2 = float(p["m"]) ** 2
    sq = math.sqrt(float(p["f0"]))
    eta = (1.0 + sq) / (1.0 - sq)

    def fresnel(c):
        c = dr.clip(c, 0.0, 1.0)
        g = dr.sqrt(eta * eta + c * c - 1.0)
        a = (g - c) / (g + c)
        b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
        return 0.5 * a * a * (1.0 + b * b)

    def f(wo, wi):
        h = dr.normalize(wo + wi)
        cd = dr.maximum(dr.dot(wi, h), COS_D_FLOOR_F32)
        g = dr.minimum(dr.minimum(2.0 * h.z * wo.z / cd, 2.0 * h.z * wi.z / cd), 1.0)
        c2 = h.z * h.z
        tan2 = dr.maximum(1.0 - c2, 0.0) / c2
        dist = dr.select(h.z > 0.0, dr.exp(-tan2 / m2) / (m2 * c2 * c2), 0.0)
        s = fresnel(cd) * dist * g / (4.0 * math.pi * wi.z * wo.z)
        return mi.Color3f(*[scale[i] * (rho_d[i] / math.pi + rho_s[i] * s) for i in range(3)])

    return f


def lambert_model(p: dict):
    a = p["albedo"]

    def f(wo, wi):
        z = dr.zeros(mi.Float, dr.width(wo.z))
        return mi.Color3f(*[z + a[i] / math.pi for i in range(3)])

    return f


MERL_DIMS = (90, 90, 180)


def read_merl(path: str, scale):
    """A MERL binary file (optionally gzip): the three channel blocks times
    the reader's scale, negative (invalid) entries as 0, as measured.rs
    `MerlTable::sample`. float64, shape (3, 90*90*180)."""
    import gzip
    raw = Path(path).read_bytes()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    dims = tuple(np.frombuffer(raw, dtype="<i4", count=3))
    n = int(np.prod(MERL_DIMS))
    if dims != MERL_DIMS or len(raw) != 12 + 3 * n * 8:
        raise SystemExit(f"{path}: not a MERL table (dims {dims}, {len(raw)} bytes)")
    vals = np.frombuffer(raw, dtype="<f8", count=3 * n, offset=12).reshape(3, n)
    return np.maximum(vals * np.asarray(scale, dtype=np.float64)[:, None], 0.0)


def merl_model(p: dict):
    """measured.rs with the nearest lookup: Rusinkiewicz half/difference
    angles (half_diff_angles), θh index 90·sqrt(θh/(π/2)), θd index
    θd/(π/2)·90, φd folded into [0, π) then /π·180, each floored and clamped.
    Angles from atan2, not acos: in float32 acos(h.z) cannot resolve θh below
    ~3e-4 rad, which would put the specular peak in the wrong cells."""
    table = read_merl(p["file"], p["scale"])
    tab = [mi.Float(table[c].astype(np.float32)) for c in range(3)]
    half_pi = math.pi / 2

    def f(wo, wi):
        h = dr.normalize(wi + wo)
        theta_h = dr.atan2(dr.sqrt(h.x * h.x + h.y * h.y), h.z)
        phi_h = dr.atan2(h.y, h.x)
        s, c = dr.sin(-phi_h), dr.cos(-phi_h)
        vx, vy, vz = wi.x * c - wi.y * s, wi.x * s + wi.y * c, wi.z
        s, c = dr.sin(-theta_h), dr.cos(-theta_h)
        dx, dy, dz = vx * c + vz * s, vy, vz * c - vx * s
        theta_d = dr.atan2(dr.sqrt(dx * dx + dy * dy), dz)
        phi_d = dr.atan2(dy, dx)
        u = dr.select(theta_h <= 0.0, 0.0, dr.sqrt(dr.maximum(theta_h, 0.0) / half_pi * 8100.0))
        v = theta_d / half_pi * 90.0
        phi_d = dr.select(phi_d < 0.0, phi_d + math.pi, phi_d)
        w = phi_d / math.pi * 180.0
        i = dr.minimum(mi.UInt32(dr.maximum(dr.floor(u), 0.0)), 89)
        j = dr.minimum(mi.UInt32(dr.maximum(dr.floor(v), 0.0)), 89)
        k = dr.minimum(mi.UInt32(dr.maximum(dr.floor(w), 0.0)), 179)
        idx = k + j * 180 + i * (180 * 90)
        return mi.Color3f(*[dr.gather(mi.Float, tab[ch], idx) for ch in range(3)])

    return f


MODELS = {"ggx": ggx_model, "ngan": ngan_model, "lambert": lambert_model, "merl": merl_model}


def bsdf_class():
    class PolylightBSDF(mi.BSDF):
        """A polylight BRDF as a Mitsuba BSDF. Mitsuba's `eval(ctx, si, wo)`
        has si.wi towards the viewer and wo towards the light, both local, and
        returns f_r * cos θ(wo); zero unless both are above the horizon.
        Sampling is cosine-weighted (used only if bsdf_samples > 0)."""

        def __init__(self, props, fn=None, label=""):
            mi.BSDF.__init__(self, props)
            self.f = fn
            self.label = label
            flags = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            self.m_components = [flags]
            self.m_flags = flags

        def _value(self, si, wo, active):
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0.0) & (mi.Frame3f.cos_theta(wo) > 0.0)
            val = self.f(si.wi, wo) * mi.Frame3f.cos_theta(wo)
            return dr.select(ok, val, mi.Color3f(0.0)), ok

        def eval(self, ctx, si, wo, active=True):
            return self._value(si, wo, active)[0]

        def pdf(self, ctx, si, wo, active=True):
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0.0)
            return dr.select(ok, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self._value(si, wo, active)[0], self.pdf(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = wo
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection)
            bs.sampled_component = mi.UInt32(0)
            v, ok = self._value(si, wo, active)
            ok = ok & (pdf > 0.0)
            bs.pdf = dr.select(ok, pdf, 0.0)
            return bs, dr.select(ok, v / dr.select(ok, pdf, 1.0), mi.Color3f(0.0))

        def eval_diffuse_reflectance(self, si, active=True):
            # The albedo guide of the denoiser (the `aov` integrator's
            # `albedo`): pi f_r at normal view and light, clamped to [0, 1].
            n = mi.Vector3f(0.0, 0.0, 1.0)
            return dr.clip(self.f(n, n) * dr.pi, 0.0, 1.0)

        def traverse(self, callback):
            pass

        def to_string(self):
            return f"PolylightBSDF[{self.label}]"

    return PolylightBSDF


def mitsuba_material(m: dict, cls):
    if m["type"] == "lambert":
        return {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(m["albedo"])}}
    if m["type"] not in MODELS:
        raise SystemExit(f"material {m['name']}: type {m['type']} has no Mitsuba port here")
    fn = MODELS[m["type"]](m)
    plugin = f"polylight_{m['name']}"
    mi.register_bsdf(plugin, lambda props, fn=fn, label=m["describe"]: cls(props, fn, label))
    return {"type": plugin}


# ------------------------------------------------------------ polylight

def run(cmd: list, what: str) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write(r.stdout + r.stderr)
        raise SystemExit(f"vs_mitsuba: {what} failed: {' '.join(map(str, cmd))}")
    return r


def child_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def self_cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def read_exr(path: Path):
    """RGBA float64 (H, W, 4). The OpenEXR package, not mi.Bitmap: reading an
    EXR with mi.Bitmap hangs after dr.set_thread_count(1) (Mitsuba 3.9.1)."""
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGBA" in ch:
            a = ch["RGBA"].pixels
        elif "RGB" in ch:
            a = ch["RGB"].pixels
        else:
            a = np.stack([ch[c].pixels for c in "RGBA" if c in ch], axis=2)
    a = np.asarray(a, dtype=np.float64)
    if a.shape[2] == 3:
        a = np.concatenate([a, np.ones(a.shape[:2] + (1,))], axis=2)
    return a


def pl_render(exe, scene, out: Path, name: str, args: list, threads: int):
    exr, st = out / f"{name}.exr", out / f"{name}.json"
    r = run([exe, "render", scene, *args, "--threads", threads, "--pixel-filter", "box", "-q", "-o", exr,
             "--stats", st], f"polylight render {name}")
    return read_exr(exr), json.loads(st.read_text()), r.stderr


# -------------------------------------------------------------- metrics

def rel_rmse(a, b, mask=None):
    """polylight metrics.rs: sqrt(sum (a-b)^2 / sum b^2), RGB, over pixels
    covered (alpha > 0) in either image."""
    if mask is None:
        mask = (a[..., 3] > 0) | (b[..., 3] > 0)
    d = a[mask][:, :3] - b[mask][:, :3]
    return float(np.sqrt((d * d).sum() / (b[mask][:, :3] ** 2).sum()))


def noise_rel(a1, a2, ref):
    """Relative RMSE of ONE image from two independent seeds: E|a1-a2|^2 = 2 s^2."""
    mask = (a1[..., 3] > 0) | (a2[..., 3] > 0) | (ref[..., 3] > 0)
    d = a1[mask][:, :3] - a2[mask][:, :3]
    return float(np.sqrt((d * d).sum() / 2 / (ref[mask][:, :3] ** 2).sum()))


def without(err, noise):
    """An error measured against a reference with noise `noise`, with that
    noise removed in quadrature (independent errors add in squares)."""
    return math.sqrt(max(err * err - noise * noise, 0.0))


def save_png(path: Path, img):
    """sRGB PNG at exposure 0, as polylight's PNGs (clamped)."""
    x = np.clip(img[..., :3], 0, 1)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    mi.Bitmap((x * 255 + 0.5).astype(np.uint8), pixel_format=mi.Bitmap.PixelFormat.RGB).write(str(path))


# ------------------------------------------------------------- the scene

def write_fan_ply(path: Path, verts, reverse: bool):
    v = np.asarray(verts, dtype="<f4")
    fan = [(0, j, j + 1) for j in range(1, len(v) - 1)]
    if reverse:
        fan = [t[::-1] for t in fan]
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(fan)}\nproperty list uchar uint vertex_indices\nend_header\n")
    body = v.tobytes() + b"".join(bytes([3]) + np.asarray(t, dtype="<u4").tobytes() for t in fan)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(head.encode() + body)
    tmp.replace(path)


def mitsuba_scene(exp: dict, exp_dir: Path, materials: dict, spp: int, sampler: str, scale: float = 1.0,
                  bsdf_samples: int = 0, aov: bool = False):
    """The Mitsuba scene; `bsdf_samples=1` is the `direct` integrator's default MIS of one light and one BSDF
    sample, 0 light sampling only (polylight's reference); `aov`: the denoiser's guides instead (the `aov`
    integrator's albedo and shading normal)."""
    cam = exp["camera"]
    integrator = ({"type": "aov", "aovs": "albedo:albedo,nn:sh_normal"} if aov else
                  {"type": "direct", "emitter_samples": 1, "bsdf_samples": bsdf_samples, "hide_emitters": True})
    d = {
        "type": "scene",
        "integrator": integrator,
        "sensor": {
            "type": "perspective", "fov_axis": "y", "fov": float(cam["fov_y"]),
            "near_clip": 1e-4, "far_clip": 1e7,
            "to_world": mi.ScalarTransform4f().look_at(origin=cam["eye"], target=cam["target"], up=cam["up"]),
            "film": {"type": "hdrfilm", "width": cam["width"], "height": cam["height"],
                     "rfilter": {"type": "box"}, "pixel_format": "rgba", "component_format": "float32"},
            "sampler": {"type": sampler, "sample_count": spp},
        },
    }
    for k, m in enumerate(exp["meshes"]):
        d[f"mesh{k}"] = {"type": "ply", "filename": str(exp_dir / m["file"]), "face_normals": False,
                         "bsdf": materials[m["material"]]}
    for k, l in enumerate(exp["lights"]):
        for side in ([False, True] if l["two_sided"] else [False]):
            f = exp_dir / f"light{k}{'_back' if side else ''}.ply"
            write_fan_ply(f, l["vertices"], side)
            d[f"light{k}{'_back' if side else ''}"] = {
                "type": "ply", "filename": str(f), "face_normals": True,
                "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [scale * x for x in l["radiance"]]}}}
    return mi.load_dict(d)


def camera_check(exp: dict, scene) -> float:
    """Largest angle (degrees) between Mitsuba's pixel-centre rays and
    polylight's (camera.rs Camera::direction)."""
    cam = exp["camera"]
    w, h = cam["width"], cam["height"]
    eye, target, up = (np.asarray(cam[k], dtype=np.float64) for k in ("eye", "target", "up"))
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    up2 = np.cross(right, fwd)
    yy, xx = np.mgrid[0:h, 0:w]
    xs, ys = xx.ravel() + 0.5, yy.ravel() + 0.5
    t = math.tan(math.radians(cam["fov_y"]) * 0.5)
    sx = (2.0 * xs / w - 1.0) * (w / h) * t
    sy = (1.0 - 2.0 * ys / h) * t
    dp = fwd[None] + right[None] * sx[:, None] + up2[None] * sy[:, None]
    dp /= np.linalg.norm(dp, axis=1, keepdims=True)
    ray, _ = scene.sensors()[0].sample_ray(0.0, 0.5, mi.Point2f(mi.Float(xs / w), mi.Float(ys / h)),
                                           mi.Point2f(0.5))
    dm = np.stack([np.array(ray.d.x), np.array(ray.d.y), np.array(ray.d.z)], 1).astype(np.float64)
    dm /= np.linalg.norm(dm, axis=1, keepdims=True)
    # atan2(|a x b|, a.b): acos of a float32 dot product cannot resolve tiny angles.
    ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(dp, dm), axis=1), (dp * dm).sum(1)))
    return float(ang.max())


# ------------------------------------------------------------ BSDF check

def direction_pairs(n: int, rng):
    """(wo, wi) local pairs: n uniform on the upper hemisphere, and n with wi
    near the mirror direction of wo (the specular peak)."""
    def hemi(k):
        v = rng.normal(size=(k, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        v[:, 2] = np.abs(v[:, 2])
        return v
    wo, wi = hemi(n), hemi(n)
    wo2 = hemi(n)
    mirror = wo2 * np.array([-1.0, -1.0, 1.0])
    wi2 = mirror + rng.normal(scale=0.05, size=(n, 3))
    wi2 /= np.linalg.norm(wi2, axis=1, keepdims=True)
    wo, wi = np.concatenate([wo, wo2]), np.concatenate([wi, wi2])
    ok = (wo[:, 2] > BSDF_MIN_COS) & (wi[:, 2] > BSDF_MIN_COS)
    return wo[ok], wi[ok]


def vec3(a):
    return mi.Vector3f(*(mi.Float(a[:, c].astype(np.float32)) for c in range(3)))


def color_np(c):
    return np.stack([np.array(c.x), np.array(c.y), np.array(c.z)], 1).astype(np.float64)


def check_bsdfs(exe, exp: dict, scene_toml: Path, work: Path, cls) -> list:
    """Each material's Mitsuba evaluation against `polylight brdf eval`, and
    the mi.BSDF wrapper (eval = f cos θ(wo) through a real BSDF call)."""
    rng = np.random.default_rng(13)
    wo, wi = direction_pairs(BSDF_PAIRS, rng)
    pairs = work / "bsdf_pairs.txt"
    # float32 inputs as Mitsuba sees them, so both sides evaluate the same directions.
    wo32 = wo.astype(np.float32).astype(np.float64)
    wi32 = wi.astype(np.float32).astype(np.float64)
    np.savetxt(pairs, np.concatenate([wo32, wi32], 1), fmt="%.17g", header="wo_x wo_y wo_z wi_x wi_y wi_z")
    rows = []
    for m in exp["materials"]:
        out = work / f"bsdf_{m['name']}.txt"
        run([exe, "brdf", "eval", scene_toml, "--material", m["name"], "--pairs", pairs, "-o", out],
            f"polylight brdf eval {m['name']}")
        ref = np.loadtxt(out, ndmin=2)
        got = color_np(MODELS[m["type"]](m)(vec3(wo32), vec3(wi32)))
        err = np.abs(got - ref) / np.maximum(np.abs(ref), BSDF_ABS_FLOOR)
        boundary = 0.0
        if m["type"] == "merl":
            # Nearest lookup: a pair within float32 rounding of a cell boundary
            # may land in the neighbouring cell; those are counted, not checked.
            far = err.max(1) > BSDF_MAX_REL_ERR
            boundary = float(far.mean())
            err = err[~far] if boundary <= MERL_MAX_BOUNDARY_FRACTION else err
        # The wrapper, through Mitsuba's BSDF interface.
        bsdf = mi.load_dict(mitsuba_material(m, cls)) if m["type"] != "lambert" else None
        wrap = 0.0
        if bsdf is not None:
            si = dr.zeros(mi.SurfaceInteraction3f, len(wo32))
            si.wi = vec3(wo32)
            si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
            val = color_np(bsdf.eval(mi.BSDFContext(), si, vec3(wi32)))
            wrap = float((np.abs(val - got * wi32[:, 2:3]) / np.maximum(np.abs(got * wi32[:, 2:3]),
                                                                      BSDF_ABS_FLOOR)).max())
        row = {"material": m["name"], "type": m["type"], "pairs": int(len(wo)),
               "max_rel_err": float(err.max()), "median_rel_err": float(np.median(err)),
               "wrapper_max_rel_err": wrap, "tolerance": BSDF_MAX_REL_ERR,
               "merl_neighbour_cell_fraction": boundary,
               "ok": bool(err.max() <= BSDF_MAX_REL_ERR and wrap <= BSDF_MAX_REL_ERR)}
        print(f"bsdf {m['name']} ({m['type']}): {len(wo)} pairs, max rel err {err.max():.2e} "
              f"(median {np.median(err):.1e}), wrapper {wrap:.1e}, tolerance {BSDF_MAX_REL_ERR:g}"
              + (f", {boundary:.1e} of pairs in a neighbouring MERL cell" if m["type"] == "merl" else "") + ": "
              f"{'ok' if row['ok'] else 'FAIL'}")
        rows.append(row)
    return rows


# ----------------------------------------------------------------- main

def mi_render(scene, spp: int, seed: int):
    t0, c0 = time.perf_counter(), self_cpu()
    img = np.array(mi.render(scene, spp=spp, seed=seed)).astype(np.float64)
    dr.sync_thread()
    return img, time.perf_counter() - t0, self_cpu() - c0


def mi_sweep(scene, spps, ref, s_ref, label: str):
    """Mitsuba at each spp: a first render (another seed) warms the kernel cache and gives the noise, the
    second is timed. Returns the sweep's entries and the timed renders by spp."""
    rows, renders = [], {}
    for spp in spps:
        a, _, cpu_a = mi_render(scene, spp, SEED_WARM + spp)
        b, wall, cpu = mi_render(scene, spp, SEED_TIMED + spp)
        e = rel_rmse(b, ref)
        s_mi = noise_rel(a, b, ref)
        renders[spp] = (b, wall, cpu)
        rows.append({"spp": spp, "cpu_seconds": cpu, "wall_seconds": wall, "first_cpu_seconds": cpu_a,
                     "rel_rmse": e, "rel_rmse_without_ref_noise": without(e, s_ref), "noise_rel": s_mi})
        print(f"mitsuba {label}{spp} spp: {cpu:.3f} s CPU ({wall:.3f} s wall), rel RMSE {e:.4e}, "
              f"own noise {s_mi:.4e}")
    return rows, renders


def interp_loglog(xs, ys, y):
    """x where the piecewise log-log line through (xs, ys) (ys decreasing)
    reaches y; extrapolated from the end segments outside the range.
    Returns (x, extrapolated)."""
    lx, ly = np.log(xs), np.log(np.maximum(ys, 1e-300))
    t = math.log(y)
    for i in range(len(xs) - 1):
        if ly[i] >= t >= ly[i + 1] and ly[i] != ly[i + 1]:
            return float(math.exp(lx[i] + (t - ly[i]) * (lx[i + 1] - lx[i]) / (ly[i + 1] - ly[i]))), False
    i = 0 if t > ly[0] else len(xs) - 2
    s = (lx[i + 1] - lx[i]) / (ly[i + 1] - ly[i]) if ly[i] != ly[i + 1] else 0.0
    return float(math.exp(lx[i] + (t - ly[i]) * s)), True


def load_average():
    try:
        return os.getloadavg()
    except OSError:
        return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", type=Path)
    ap.add_argument("-o", "--out", type=Path, default=None, help="output folder [out/vs_mitsuba/SCENE]")
    ap.add_argument("--polylight", type=Path, default=ROOT / "target" / "release" / "polylight",
                    help="polylight binary [target/release/polylight]")
    ap.add_argument("--width", type=int, default=320, help="image width (small by default, for speed) [320]")
    ap.add_argument("--height", type=int, default=180, help="image height [180]")
    ap.add_argument("--native", action="store_true", help="keep the scene's own resolution")
    ap.add_argument("--threads", type=int, default=1, help="threads of both renderers [1]")
    ap.add_argument("--ref-spp", type=int, default=4096, help="polylight reference spp, a square [4096]")
    ap.add_argument("--mi-spp", default="1,4,16,64,256,1024,4096", help="Mitsuba sweep [1,4,...,4096]")
    ap.add_argument("--mi-sampler", default="stratified", help="Mitsuba sampler [stratified]")
    ap.add_argument("--variant", default="llvm_ad_rgb", help="Mitsuba variant [llvm_ad_rgb]")
    ap.add_argument("--methods", default="bspvt,wang",
                    help="polylight methods (any but reference; ratio and hybrid once per --shadow-rays) [bspvt,wang]")
    ap.add_argument("--shadow-rays", default="4,16",
                    help="shadow rays per light and evaluation of the ratio and hybrid methods, a list [4,16]")
    ap.add_argument("--oidn", action="store_true",
                    help="also denoise each light-sampling render of the sweep with Intel Open Image Denoise "
                         "(pyoidn; albedo and normal guides from the aov integrator at the same spp, their "
                         "render and the denoise counted in the time)")
    ap.add_argument("--mis", action="store_true",
                    help="also sweep Mitsuba with its default MIS (emitter_samples=1, bsdf_samples=1); each row's "
                         "Mitsuba is then the faster of the two integrators at that row's error")
    ap.add_argument("--orders", default="4,8,16")
    ap.add_argument("--shadings", default="vertex,pixel")
    ap.add_argument("--timed-frames", type=int, default=3, help="timed frames per polylight method [3]")
    ap.add_argument("--pixel-samples", type=int, default=4,
                    help="samples per pixel of the SH methods' image formation, a square (polylight's default) [4]")
    ap.add_argument("--refine", action="store_true",
                    help="precompute with --refine: the SH methods shade the refined mesh (same surface)")
    ap.add_argument("--agree", action="store_true", help="the agreement test only (see the module docs)")
    ap.add_argument("--agree-mi-spp", type=int, default=1024)
    ap.add_argument("--reuse", type=Path, default=None,
                    help="take the reference and polylight's rows from this earlier output folder (same scene "
                         "and size) and run only the Mitsuba sweep, e.g. with another --mi-sampler")
    ap.add_argument("--checks-only", action="store_true",
                    help="the BSDF checks (every material of the scene, used or not) and the camera check only")
    ap.add_argument("--diag-mi-light-scale", type=float, default=1.0,
                    help="(diagnostic) scale Mitsuba's light radiance: shows --agree detects a bias")
    args = ap.parse_args(argv)

    exe = args.polylight
    if not exe.exists():
        raise SystemExit(f"vs_mitsuba: {exe} does not exist (cargo build --release -p polylight)")
    setup_mitsuba(args.variant, args.threads)
    out = args.out or ROOT / "out" / "vs_mitsuba" / args.scene.stem
    out.mkdir(parents=True, exist_ok=True)
    exp_dir = out / "export"
    if exp_dir.exists():
        shutil.rmtree(exp_dir)
    size = [] if (args.native or args.agree or args.checks_only) else ["--width", args.width, "--height", args.height]
    r = subprocess.run([str(c) for c in [exe, "export", args.scene, "-o", exp_dir, *size]], capture_output=True,
                       text=True)
    if r.returncode != 0:
        sys.stderr.write(r.stderr)
        if "does not exist" in r.stderr:
            skip(f"{args.scene} refers to files that are absent (the dragon: scripts/fetch_assets.sh)")
        raise SystemExit("vs_mitsuba: polylight export failed")
    exp = json.loads((exp_dir / "scene.json").read_text())
    scene_toml = exp_dir / "scene.toml"
    cam = exp["camera"]
    report = {"scene": str(args.scene), "width": cam["width"], "height": cam["height"], "threads": args.threads,
              "mitsuba": mi.__version__, "drjit": dr.__version__, "variant": args.variant,
              "drjit_libllvm": os.environ.get("DRJIT_LIBLLVM_PATH"), "mi_sampler": args.mi_sampler,
              "filter": "box, 1 pixel (|offset| <= 1/2 per axis, weight 1) on both sides",
              "integrator": "direct, emitter_samples=1, bsdf_samples=0, hide_emitters=True",
              "load_average_start": load_average(), "degenerate_triangles_dropped":
                  exp["degenerate_triangles_dropped"]}
    print(f"{args.scene}: {cam['width']}x{cam['height']}, {len(exp['meshes'])} meshes "
          f"({sum(m['triangles'] for m in exp['meshes'])} triangles), {len(exp['lights'])} lights; "
          f"Mitsuba {mi.__version__} {args.variant}, {args.threads} thread(s)")

    cls = bsdf_class()
    report["bsdf_check"] = check_bsdfs(exe, exp, scene_toml, exp_dir, cls)
    materials = {m["name"]: mitsuba_material(m, cls) for m in exp["materials"]}
    scene = mitsuba_scene(exp, exp_dir, materials, 16, args.mi_sampler, args.diag_mi_light_scale)
    ang = camera_check(exp, scene)
    report["camera_max_angle_deg"] = ang
    print(f"camera: Mitsuba vs polylight pixel-centre rays differ by at most {ang:.1e} deg "
          f"(tolerance {CAMERA_MAX_ANGLE_DEG:g}; a pixel is {cam['fov_y'] / cam['height']:.3f} deg)")
    checks_ok = ang <= CAMERA_MAX_ANGLE_DEG and all(r["ok"] for r in report["bsdf_check"])
    if args.checks_only:
        (out / "report.json").write_text(json.dumps(report, indent=1) + "\n")
        return 0 if checks_ok else 1

    # The reference: two seeds.
    refs, ref_stats = [], []
    prev = json.loads((args.reuse / "report.json").read_text()) if args.reuse else None
    if prev and (prev["width"], prev["height"], prev["reference"]["spp"]) != (cam["width"], cam["height"],
                                                                            args.ref_spp):
        raise SystemExit(f"--reuse {args.reuse}: another resolution or reference spp")
    for seed in (0, 1):
        name = f"reference_seed{seed}"
        if prev:
            refs.append(read_exr(args.reuse / f"{name}.exr"))
            ref_stats.append(json.loads((args.reuse / f"{name}.json").read_text()))
            continue
        img, st, _ = pl_render(exe, scene_toml, out, name,
                               ["--method", "reference", "--spp", args.ref_spp, "--seed", seed], args.threads)
        refs.append(img)
        ref_stats.append(st)
    ref = (refs[0] + refs[1]) / 2
    s_ref1 = noise_rel(refs[0], refs[1], ref)
    s_ref = s_ref1 / math.sqrt(2)  # the mean of the two
    report["reference"] = {"method": "polylight render --method reference --pixel-filter box (mean of seeds 0, 1)",
                           "spp": args.ref_spp, "noise_rel_one_seed": s_ref1, "noise_rel_mean": s_ref,
                           "render_seconds": [s["render_seconds"] for s in ref_stats],
                           "render_cpu_seconds": [s.get("render_cpu_seconds") for s in ref_stats]}
    print(f"reference: polylight {args.ref_spp} spp x 2 seeds, noise (rel RMSE) of one {s_ref1:.3e}, "
          f"of the mean {s_ref:.3e}; {ref_stats[0]['render_seconds']:.1f} s per seed")

    if args.agree:
        ms = [mi_render(scene, args.agree_mi_spp, SEED_REF + s)[0] for s in (0, 1)]
        mean_mi = (ms[0] + ms[1]) / 2
        s_mi = noise_rel(ms[0], ms[1], ref) / math.sqrt(2)
        d = rel_rmse(mean_mi, ref)
        expected = math.hypot(s_ref, s_mi)
        cov = int(((mean_mi[..., 3] > 0) != (ref[..., 3] > 0)).sum())
        ok = d <= AGREE_FACTOR * expected
        report["agree"] = {"mitsuba_spp": args.agree_mi_spp, "rel_rmse_mi_vs_pl": d, "noise_pl_mean": s_ref,
                           "noise_mi_mean": s_mi, "expected": expected, "ratio": d / expected,
                           "factor": AGREE_FACTOR, "coverage_mismatch_pixels": cov, "ok": ok}
        print(f"agree: rel RMSE Mitsuba ({args.agree_mi_spp} spp x 2) vs polylight ({args.ref_spp} spp x 2) "
              f"= {d:.3e}; noise explains {expected:.3e} (pl {s_ref:.2e}, mi {s_mi:.2e}); "
              f"ratio {d / expected:.2f} <= {AGREE_FACTOR}: {'ok' if ok else 'FAIL'}; "
              f"pixels covered in one only: {cov}")
        save_png(out / "mitsuba_mean.png", mean_mi)
        save_png(out / "polylight_mean.png", ref)
        (out / "report.json").write_text(json.dumps(report, indent=1) + "\n")
        return 0 if ok and checks_ok else 1
    if not checks_ok:
        raise SystemExit("vs_mitsuba: a BSDF or camera check failed (see above)")

    # polylight SH methods: precomputation, then frames.
    methods = [m for m in args.methods.split(",") if m]
    orders = [int(n) for n in args.orders.split(",") if n]
    shadings = [s for s in args.shadings.split(",") if s]
    pre = {"brdf_projection_seconds": 0.0}
    if prev:
        methods = []
        rows = [{k: v for k, v in r.items() if k in REUSED_ROW_KEYS} for r in prev["table"]]
        pre = prev["precompute"]
        report["reused_from"] = str(args.reuse)
    if any(m in ("bspvt", "wang", "hybrid") for m in methods):
        sh = ["--sh-orders", ",".join(map(str, orders))] if "wang" in methods else []
        t0, c0 = time.perf_counter(), child_cpu()
        refine = ["--refine"] if args.refine else []
        run([exe, "precompute", scene_toml, "--threads", args.threads, "-q", *sh, *refine], "polylight precompute")
        pre = {"visibility_wall_seconds": time.perf_counter() - t0, "visibility_cpu_seconds": child_cpu() - c0,
               "brdf_projection_seconds": 0.0}
        print(f"precompute: visibility {pre['visibility_wall_seconds']:.1f} s wall, "
              f"{pre['visibility_cpu_seconds']:.1f} s CPU")
    rows = [] if not prev else rows
    rays_list = [int(x) for x in args.shadow_rays.split(",") if x]
    runs = [(meth, s_rays) for meth in methods
            for s_rays in (rays_list if meth in ("ratio", "hybrid") else [None])]
    for n in sorted(orders, reverse=True) if methods else []:  # the highest order's table serves the lower ones
        for meth, s_rays in runs:
            for sh in shadings:
                name = f"{meth}_n{n}_{sh}" + (f"_s{s_rays}" if s_rays else "")
                rays_arg = ["--shadow-rays", s_rays] if s_rays else []
                img, st, err_text = pl_render(exe, scene_toml, out, name,
                                              ["--method", meth, "--order", n, "--shading", sh,
                                               "--pixel-samples", args.pixel_samples, *rays_arg,
                                               "--timed-frames", args.timed_frames], args.threads)
                pre["brdf_projection_seconds"] += sum(
                    float(l.split("projected in ")[1].split(" s")[0]) for l in err_text.splitlines()
                    if "projected in " in l)
                e = rel_rmse(img, ref)
                frames = st["timed_frame_seconds"] or [st["frame_seconds"]]
                cpus = [c for c in (st["timed_frame_cpu_seconds"] or [st["frame_cpu_seconds"]]) if c is not None]
                rows.append({"method": meth, "order": n, "shading": sh, "pixel_samples": args.pixel_samples,
                             "shadow_rays": s_rays, "ray_evaluations": st.get("ray_evaluations"),
                             "evaluations": st.get("evaluations"),
                             "frame_seconds": float(np.median(frames)),
                             "frame_cpu_seconds": float(np.median(cpus)) if cpus else None,
                             "first_frame_seconds": st["frame_seconds"],
                             "primary_seconds": st["primary_seconds"],
                             "visible_vertices": st["visible_vertices"],
                             "rel_rmse": e, "rel_rmse_without_ref_noise": without(e, s_ref)})
                print(f"{name}: rel RMSE {e:.4e}, frame {rows[-1]['frame_seconds'] * 1e3:.1f} ms wall "
                      f"/ {(rows[-1]['frame_cpu_seconds'] or float('nan')) * 1e3:.1f} ms CPU")
    pre["refine"] = bool(args.refine)
    report["precompute"] = pre

    # Mitsuba sweep.
    spps_mi = [int(s) for s in args.mi_spp.split(",") if s]
    sweep, timed_renders = mi_sweep(scene, spps_mi, ref, s_ref, "")
    if sweep:
        top = max(sweep, key=lambda x: x["spp"])
        save_png(out / f"mitsuba_{top['spp']}spp.png", timed_renders[top["spp"]][0])
        agree_ratio = top["rel_rmse"] / math.hypot(top["noise_rel"], s_ref)
        report["agreement_at_top_spp"] = {"spp": top["spp"], "rel_rmse": top["rel_rmse"],
                                          "noise_mi": top["noise_rel"], "noise_ref": s_ref, "ratio": agree_ratio}
        print(f"agreement at {top['spp']} spp: rel RMSE / sqrt(noise_mi^2 + noise_ref^2) = {agree_ratio:.2f}")
    report["mitsuba_sweep"] = sweep
    save_png(out / "reference_mean.png", ref)
    sweeps = {"light sampling": sweep}
    if args.mis:
        mis_scene = mitsuba_scene(exp, exp_dir, materials, 16, args.mi_sampler, args.diag_mi_light_scale,
                                  bsdf_samples=1)
        mis, _ = mi_sweep(mis_scene, spps_mi, ref, s_ref, "MIS ")
        report["mitsuba_mis_sweep"] = mis
        sweeps["MIS"] = mis

    if args.oidn:
        import pyoidn
        aov_scene = mitsuba_scene(exp, exp_dir, materials, 16, args.mi_sampler, aov=True)
        den = []
        for spp in spps_mi:
            b, wall, cpu = timed_renders[spp]  # the sweep's timed render
            mi_render(aov_scene, spp, SEED_WARM + spp)  # warms the guides' kernel, as the sweep does
            guides, wall_g, cpu_g = mi_render(aov_scene, spp, SEED_TIMED + spp)
            t0, c0 = time.perf_counter(), self_cpu()
            albedo = np.ascontiguousarray(guides[..., -6:-3], dtype=np.float32)
            normal = np.ascontiguousarray(guides[..., -3:], dtype=np.float32)
            out_rgb = pyoidn.denoise(np.ascontiguousarray(np.maximum(b[..., :3], 0.0), dtype=np.float32),
                                     albedo, normal, hdr=True, quality="high")
            wall_d, cpu_d = time.perf_counter() - t0, self_cpu() - c0
            img = b.copy()
            img[..., :3] = out_rgb
            e = rel_rmse(img, ref)
            den.append({"spp": spp, "cpu_seconds": cpu + cpu_g + cpu_d, "wall_seconds": wall + wall_g + wall_d,
                        "render_cpu_seconds": cpu, "guides_cpu_seconds": cpu_g, "denoise_cpu_seconds": cpu_d,
                        "rel_rmse": e, "rel_rmse_without_ref_noise": without(e, s_ref)})
            print(f"mitsuba {spp} spp + OIDN: {den[-1]['cpu_seconds']:.3f} s CPU (render {cpu:.3f}, guides "
                  f"{cpu_g:.3f}, denoise {cpu_d:.3f}), rel RMSE {e:.4e}")
            if spp == max(spps_mi):
                save_png(out / f"mitsuba_{spp}spp_oidn.png", img)
        report["mitsuba_oidn_sweep"] = den

    for r in rows:
        target = r["rel_rmse_without_ref_noise"]
        best = None
        for label, sw in sweeps.items():
            spps = np.array([x["spp"] for x in sw], dtype=float)
            cpus = np.array([x["cpu_seconds"] for x in sw])
            errs = np.array([x["rel_rmse_without_ref_noise"] for x in sw])
            spp_eq, ext = interp_loglog(spps, errs, target)
            t_eq, _ = interp_loglog(cpus, errs, target)
            r[f"mitsuba_cpu_seconds_same_error_{label.replace(' ', '_')}"] = t_eq
            if best is None or t_eq < best[1]:
                best = (spp_eq, t_eq, ext, label)
        if report.get("mitsuba_oidn_sweep"):
            sw = report["mitsuba_oidn_sweep"]
            t_oidn, ext_oidn = interp_loglog(np.array([x["cpu_seconds"] for x in sw]),
                                             np.array([x["rel_rmse_without_ref_noise"] for x in sw]), target)
            r.update({"mitsuba_oidn_cpu_seconds_same_error": t_oidn, "mitsuba_oidn_extrapolated": ext_oidn,
                      "speedup_cpu_oidn": t_oidn / r["frame_cpu_seconds"] if r["frame_cpu_seconds"] else None})
        spp_eq, t_eq, ext, label = best
        r.update({"mitsuba_spp_same_error": spp_eq, "mitsuba_cpu_seconds_same_error": t_eq,
                  "extrapolated": ext, "mitsuba_integrator": label,
                  "speedup_cpu": t_eq / r["frame_cpu_seconds"] if r["frame_cpu_seconds"] else None})
    report["table"] = rows
    report["load_average_end"] = load_average()
    (out / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    md = markdown(report)
    (out / "report.md").write_text(md)
    print(md)
    return 0


# The polylight measurements of a row (--reuse); Mitsuba's columns are recomputed.
REUSED_ROW_KEYS = ("method", "order", "shading", "pixel_samples", "shadow_rays", "ray_evaluations", "evaluations", "frame_seconds", "frame_cpu_seconds", "first_frame_seconds",
                   "primary_seconds", "visible_vertices", "rel_rmse", "rel_rmse_without_ref_noise")


def markdown(rep: dict) -> str:
    p = rep.get("precompute", {})
    lines = [
        f"**{rep['scene']}** at {rep['width']}×{rep['height']}, {rep['threads']} thread(s) each; filter: "
        f"{rep['filter']}; Mitsuba {rep['mitsuba']} `{rep['variant']}`, `{rep['mi_sampler']}` sampler, "
        f"{rep['integrator']}.",
        "",
        f"Reference: polylight `--method reference`, {rep['reference']['spp']} spp × 2 seeds (mean), "
        f"noise {rep['reference']['noise_rel_mean']:.2e} rel. RMSE (one seed "
        f"{rep['reference']['noise_rel_one_seed']:.2e}). Errors below have it removed in quadrature.",
        "",
        f"Precomputation (once per scene, not in the frame times): visibility "
        f"{p.get('visibility_cpu_seconds', 0):.1f} s CPU ({p.get('visibility_wall_seconds', 0):.1f} s wall), "
        f"BRDF SH projection {p.get('brdf_projection_seconds', 0):.1f} s.",
        "",
        "| method | n | shading | pl frame CPU (wall) | rel RMSE | Mitsuba spp, same error | Mitsuba CPU s | "
        "Mitsuba integrator | speed-up | Mitsuba + OIDN CPU s | speed-up vs + OIDN | "
        "frames amortising the precomputation |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    pre_total = p.get("visibility_cpu_seconds", 0) + p.get("brdf_projection_seconds", 0)
    for r in rep["table"]:
        mark = " (extrap.)" if r["extrapolated"] else ""
        fc = r["frame_cpu_seconds"] or float("nan")
        gain = r["mitsuba_cpu_seconds_same_error"] - fc
        amort = f"{math.ceil(pre_total / gain)}" if gain > 0 else "never"
        meth = r["method"] + (f", {r['shadow_rays']} rays" if r.get("shadow_rays") else "")
        if "mitsuba_oidn_cpu_seconds_same_error" in r:
            om = " (extrap.)" if r["mitsuba_oidn_extrapolated"] else ""
            oidn_t = f"{r['mitsuba_oidn_cpu_seconds_same_error']:.3g}{om}"
            oidn_s = f"{(r['speedup_cpu_oidn'] or float('nan')):.3g}×"
        else:
            oidn_t = oidn_s = "—"
        lines.append(
            f"| {meth} | {r['order']} | {r['shading']}, S = {r.get('pixel_samples', 4)} | "
            f"{fc * 1e3:.1f} ms ({r['frame_seconds'] * 1e3:.1f}) | "
            f"{r['rel_rmse_without_ref_noise']:.3e} | {r['mitsuba_spp_same_error']:.3g}{mark} | "
            f"{r['mitsuba_cpu_seconds_same_error']:.3g}{mark} | {r.get('mitsuba_integrator', 'light sampling')} | "
            f"{(r['speedup_cpu'] or float('nan')):.3g}× | {oidn_t} | {oidn_s} | {amort} |")
    lines += ["", "Mitsuba sweep (timed render; the first render of each spp, another seed, warms the kernel "
              "cache and gives the noise):", "",
              "| spp | CPU s | wall s | rel RMSE vs reference | own noise |", "|---|---|---|---|---|"]
    for s in rep["mitsuba_sweep"]:
        lines.append(f"| {s['spp']} | {s['cpu_seconds']:.3f} | {s['wall_seconds']:.3f} | "
                     f"{s['rel_rmse_without_ref_noise']:.3e} | {s['noise_rel']:.3e} |")
    if rep.get("mitsuba_oidn_sweep"):
        lines += ["", "Mitsuba (light sampling) + Intel Open Image Denoise (`high` quality, HDR; albedo and normal "
                  "guides from the `aov` integrator at the same spp), every part timed:", "",
                  "| spp | CPU s (render + guides + denoise) | rel RMSE vs reference |", "|---|---|---|"]
        for s in rep["mitsuba_oidn_sweep"]:
            lines.append(f"| {s['spp']} | {s['cpu_seconds']:.3f} ({s['render_cpu_seconds']:.3f} + "
                         f"{s['guides_cpu_seconds']:.3f} + {s['denoise_cpu_seconds']:.3f}) | "
                         f"{s['rel_rmse_without_ref_noise']:.3e} |")
    if rep.get("mitsuba_mis_sweep"):
        lines += ["", "Mitsuba with MIS (`emitter_samples = 1, bsdf_samples = 1`):", "",
                  "| spp | CPU s | wall s | rel RMSE vs reference | own noise |", "|---|---|---|---|---|"]
        for s in rep["mitsuba_mis_sweep"]:
            lines.append(f"| {s['spp']} | {s['cpu_seconds']:.3f} | {s['wall_seconds']:.3f} | "
                         f"{s['rel_rmse_without_ref_noise']:.3e} | {s['noise_rel']:.3e} |")
    a = rep.get("agreement_at_top_spp")
    if a:
        lines += ["", f"Agreement at {a['spp']} spp: rel RMSE {a['rel_rmse']:.3e} against "
                  f"{math.hypot(a['noise_mi'], a['noise_ref']):.3e} expected from noise (ratio {a['ratio']:.2f})."]
    lines += ["", "BSDF checks (Mitsuba port vs `polylight brdf eval`): " + "; ".join(
        f"{b['material']} ({b['type']}) max rel err {b['max_rel_err']:.1e}" for b in rep["bsdf_check"]) + ".",
        f"Load average start / end: {rep['load_average_start']} / {rep.get('load_average_end')}.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    ensure_venv()
    sys.exit(main())
