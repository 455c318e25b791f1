"""LWIR image formation for the simulated Topdon TC001 (8-14 um, 256x192, ~56 deg HFOV).

Per pixel, from the surface the ray hits (temperature T_s, emissivity eps):

    L = eps * B(T_s) + (1 - eps) * B(T_amb)                      radiance (reflected ambient)
    L_o = G_sigma * L                                            optics blur (Gaussian PSF)
    L_n = L_o + n,  n ~ N(0, (NETD * dB/dT)^2)                   sensor noise, NETD ~ 40 mK
    T_app = B^-1((L_n - (1 - eps_c) B(T_amb)) / eps_c)            raw reading, camera eps_c = 0.95
    I = clip((L_n - L_lo) / (L_hi - L_lo), 0, 1)                 gain
    RGB = palette(I)                                             Iron (or Rainbow)

with the gain's range, `gain`:
    auto:     L_lo, L_hi = percentiles (0.5, 99.5) of the frame's own L_n   per-frame AGC
    ambient:  L_lo, L_hi = B(T_amb + s_lo), B(T_amb + s_hi)                   ambient-referenced

B(T) = integral over 8-14 um of Planck's law, tabulated once. The automatic gain stretches each
frame between low/high percentiles of its own radiance: the image is relative, not radiometric,
so a cold bottle near ambient has weak contrast (as the paper reports) while the raw reading
stays in degC. `auto` is the camera's default pseudo-colour output, what the paper's policy sees.
It also means a hotter object entering the view dims everything else: the hot bottle's colour
then depends on what else is in the frame. `ambient` fixes the range relative to the ambient
temperature (span s = (s_lo, s_hi) K), one of the preprocessing extensions the paper's Discussion
names ("ambient-reference normalization"): a surface's colour then depends on its own
temperature only, and anything hotter than T_amb + s_hi saturates.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from studio.errors import StudioInputError

H_PLANCK = 6.62607015e-34
C_LIGHT = 2.99792458e8
K_BOLTZMANN = 1.380649e-23
ZERO_C_K = 273.15
LUT_T0_K, LUT_STEP_K = 200.0, 0.05
LUT_T_K = LUT_T0_K + LUT_STEP_K * np.arange(8000)
PALETTES = ("iron", "rainbow")
GAINS = ("auto", "ambient")


@dataclass(frozen=True)
class ThermalCameraConfig:
    native_width: int = 256
    native_height: int = 192
    hfov_deg: float = 56.0
    fps: float = 25.0
    netd_k: float = 0.040
    psf_sigma_px: float = 0.7
    band_um: tuple[float, float] = (8.0, 14.0)
    camera_emissivity: float = 0.95
    gain: str = "auto"  # GAINS: per-frame AGC (the camera's default) or ambient-referenced
    gain_percentiles: tuple[float, float] = (0.5, 99.5)  # `auto`
    ambient_span_k: tuple[float, float] = (-4.0, 40.0)  # `ambient`: range T_amb + span [K]
    palette: str = "iron"

    def __post_init__(self) -> None:
        if self.palette not in PALETTES:
            raise StudioInputError(
                f"Unknown thermal palette {self.palette!r}; available: {list(PALETTES)}"
            )
        if self.gain not in GAINS:
            raise StudioInputError(f"Unknown thermal gain {self.gain!r}; available: {list(GAINS)}")
        if not self.ambient_span_k[0] < self.ambient_span_k[1]:
            raise StudioInputError(f"ambient_span_k must be (low, high), got {self.ambient_span_k}")
        if not 0 < self.netd_k < 1:
            raise StudioInputError(f"netd_k must be in (0, 1) K, got {self.netd_k}")


@cache
def _band_lut(band_um: tuple[float, float]) -> np.ndarray:
    lam = np.linspace(band_um[0], band_um[1], 240) * 1e-6
    T = LUT_T_K[:, None]
    spectral = (
        2 * H_PLANCK * C_LIGHT**2 / lam**5 / np.expm1(H_PLANCK * C_LIGHT / (lam * K_BOLTZMANN * T))
    )
    return np.asarray(np.trapezoid(spectral, lam, axis=1))  # W / (m^2 sr)


def band_radiance(
    temperature_c: np.ndarray | float, band_um: tuple[float, float] = (8.0, 14.0)
) -> np.ndarray:
    """B(T): in-band blackbody radiance [W/(m^2 sr)] of a surface at `temperature_c`."""
    return np.asarray(band_radiance_and_slope(temperature_c, band_um)[0])


def band_radiance_and_slope(
    temperature_c: np.ndarray | float, band_um: tuple[float, float] = (8.0, 14.0)
) -> tuple[np.ndarray, np.ndarray]:
    """B(T) and dB/dT [W/(m^2 sr K)], linear interpolation in the uniform table (float32)."""
    lut = _band_lut(band_um).astype(np.float32)
    x = (
        np.asarray(temperature_c, dtype=np.float32) + np.float32(ZERO_C_K - LUT_T0_K)
    ) / np.float32(LUT_STEP_K)
    x = np.clip(x, 0, len(lut) - 1.001)
    i = x.astype(np.int32)
    lo, hi = lut[i], lut[i + 1]
    return lo + (hi - lo) * (x - i), (hi - lo) / np.float32(LUT_STEP_K)


@cache
def _inverse_lut(band_um: tuple[float, float]) -> tuple[np.ndarray, float, float]:
    """T [degC] on a uniform grid of radiance (B is monotonic), for O(1) inversion."""
    lut = _band_lut(band_um)
    L = np.linspace(lut[0], lut[-1], 16384)
    T = (np.interp(L, lut, LUT_T_K) - ZERO_C_K).astype(np.float32)
    return T, float(L[0]), float(L[1] - L[0])


def brightness_temperature_c(
    radiance: np.ndarray, band_um: tuple[float, float] = (8.0, 14.0)
) -> np.ndarray:
    """B^-1(L) [degC], linear interpolation in a uniform radiance table."""
    T, L0, dL = _inverse_lut(band_um)
    x = np.clip(
        (np.asarray(radiance, dtype=np.float32) - np.float32(L0)) / np.float32(dL),
        0,
        len(T) - 1.001,
    )
    i = x.astype(np.int32)
    return T[i] + (T[i + 1] - T[i]) * (x - i)


@cache
def palette_lut(name: str) -> np.ndarray:
    """(256, 3) uint8 RGB lookup table."""
    if name == "rainbow":
        grey = np.arange(256, dtype=np.uint8)[:, None]
        return cv2.applyColorMap(grey, cv2.COLORMAP_RAINBOW)[:, 0, ::-1].copy()
    if name != "iron":
        raise StudioInputError(f"Unknown thermal palette {name!r}; available: {list(PALETTES)}")
    # The "ironbow" palette of thermal cameras: black - indigo - magenta - orange - yellow - white.
    stops = np.array([0.0, 0.12, 0.3, 0.5, 0.7, 0.88, 1.0])
    colours = np.array(
        [
            [0, 0, 10],
            [35, 5, 110],
            [140, 10, 150],
            [215, 55, 70],
            [245, 140, 10],
            [255, 215, 45],
            [255, 255, 245],
        ],
        dtype=float,
    )
    x = np.linspace(0, 1, 256)
    return (
        np.stack([np.interp(x, stops, colours[:, c]) for c in range(3)], axis=1)
        .round()
        .astype(np.uint8)
    )


@dataclass(frozen=True)
class ThermalImage:
    rgb: np.ndarray  # (H, W, 3) uint8, palette applied
    temperature_c: np.ndarray  # (H, W) float32, the camera's raw reading


def scene_radiance(
    surface_c: np.ndarray, emissivity: np.ndarray, *, ambient_c: float, band_um: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """L = eps B(T_s) + (1 - eps) B(T_amb) and dB/dT(T_s) per pixel (float32)."""
    B_amb = np.float32(band_radiance(float(ambient_c), band_um))
    B_s, dB_dT = band_radiance_and_slope(surface_c, band_um)
    eps = np.asarray(emissivity, dtype=np.float32)
    return (eps * B_s + (np.float32(1.0) - eps) * B_amb).astype(np.float32), dB_dT


def form_thermal_image(
    surface_c: np.ndarray,
    emissivity: np.ndarray,
    *,
    ambient_c: float,
    config: ThermalCameraConfig,
    rng: np.random.Generator,
) -> ThermalImage:
    """The native-resolution LWIR frame from per-pixel surface temperature and emissivity."""
    L, dB_dT = scene_radiance(surface_c, emissivity, ambient_c=ambient_c, band_um=config.band_um)
    return image_from_radiance(L, dB_dT, ambient_c=ambient_c, config=config, rng=rng)


def image_from_radiance(
    L: np.ndarray,
    dB_dT: np.ndarray,
    *,
    ambient_c: float,
    config: ThermalCameraConfig,
    rng: np.random.Generator,
    crop: tuple[slice, slice] | None = None,
) -> ThermalImage:
    """The LWIR frame from the scene radiance L (H, W) and dB/dT: blur, noise, reading, gain.

    The whole native frame is blurred, made noisy and sets the automatic gain (as the camera
    does); `crop` (rows, cols) limits the returned reading and colours to the part of the frame
    that is kept, which saves the per-pixel inversion and palette of the rest.
    """
    band = config.band_um
    B_amb = float(band_radiance(float(ambient_c), band))
    noise = rng.standard_normal(L.shape, dtype=np.float32) * (np.float32(config.netd_k) * dB_dT)
    L = cv2.GaussianBlur(np.asarray(L, dtype=np.float32), (0, 0), config.psf_sigma_px) + noise
    if config.gain == "ambient":
        lo, hi = (float(band_radiance(ambient_c + s, band)) for s in config.ambient_span_k)
    else:  # AGC: the histogram of a subsample
        lo, hi = np.percentile(L[::2, ::2], config.gain_percentiles)
    if crop is not None:
        L = L[crop]
    eps_c = config.camera_emissivity
    t_app = brightness_temperature_c((L - (1 - eps_c) * B_amb) / eps_c, band).astype(np.float32)
    span = max(float(hi - lo), 1e-6)
    idx = np.clip((L - lo) * np.float32(255.0 / span), 0, 255).astype(np.uint8)
    rgb = cv2.applyColorMap(idx, _cv_palette(config.palette))[..., ::-1]
    return ThermalImage(np.ascontiguousarray(rgb), t_app)


@cache
def _cv_palette(name: str) -> np.ndarray:
    """`palette_lut` as OpenCV's applyColorMap wants it: (256, 1, 3) BGR."""
    return palette_lut(name)[:, None, ::-1].copy()
