"""UsdGeom.Camera to the core's camera, with the image's aspect ratio applied.

Perspective and orthographic projections, apertures and their offsets, the clipping
range, and `fStop`/`focusDistance` depth of field (off when fStop is 0 or the render
settings disable it) are read from the camera at each frame. The aperture is conformed to
the image aspect ratio (width x pixelAspectRatio / height) by the RenderSettings'
`aspectRatioConformPolicy`, as CameraUtilConformWindow does. A stage without a camera
gets a default one that frames the scene's bounds, looking along -Z (+Y for Z-up
stages) from 20 degrees above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tessera.renderer._usd import Gf, Usd, UsdGeom
from tessera.renderer.delegate.records import CameraDesc

DEFAULT_FOCAL_LENGTH = 50.0  # UsdGeomCamera's fallbacks, in tenths of a scene unit
DEFAULT_HORIZONTAL_APERTURE = 20.955
DEFAULT_VERTICAL_APERTURE = 15.2908
DEFAULT_CAMERA_PITCH = -20.0  # degrees: the default camera looks slightly down


@dataclass(frozen=True)
class Conformed:
    horizontal_aperture: float
    vertical_aperture: float
    pixel_aspect: float


def conform_aperture(horizontal: float, vertical: float, width: int, height: int,
                     pixel_aspect: float, policy: str) -> Conformed:
    """Apertures (and pixel aspect) made to fit the image, per UsdRender's
    aspectRatioConformPolicy."""
    target = width * pixel_aspect / height
    aspect = horizontal / vertical if vertical > 0 else target
    if policy == "adjustPixelAspectRatio":
        return Conformed(horizontal, vertical, aspect * height / width)
    if policy == "adjustApertureWidth":
        return Conformed(vertical * target, vertical, pixel_aspect)
    if policy == "adjustApertureHeight":
        return Conformed(horizontal, horizontal / target, pixel_aspect)
    grow = policy == "expandAperture"
    if (aspect > target) == grow:  # expand: make the height fit; crop: cut the width
        return Conformed(horizontal, horizontal / target, pixel_aspect)
    return Conformed(vertical * target, vertical, pixel_aspect)


def camera_aspect(prim: Usd.Prim, time: Usd.TimeCode) -> float:
    """The aperture aspect ratio of a camera prim (used for the default resolution)."""
    cam = UsdGeom.Camera(prim)
    h = cam.GetHorizontalApertureAttr().Get(time) or DEFAULT_HORIZONTAL_APERTURE
    v = cam.GetVerticalApertureAttr().Get(time) or DEFAULT_VERTICAL_APERTURE
    return float(h) / float(v)


class CameraReader:
    """One UsdGeom.Camera prim."""

    def __init__(self, prim: Usd.Prim):
        self.prim = prim
        self.camera = UsdGeom.Camera(prim)

    def read(self, time: Usd.TimeCode, width: int, height: int, pixel_aspect: float,
             policy: str, disable_dof: bool) -> tuple[CameraDesc, float]:
        """The camera at a time and the pixel aspect ratio to render with."""
        gf = self.camera.GetCamera(time)
        conformed = conform_aperture(gf.horizontalAperture, gf.verticalAperture, width, height,
                                     pixel_aspect, policy)
        clipping = gf.clippingRange
        f_stop = 0.0 if disable_dof else float(gf.fStop)
        projection = "orthographic" if gf.projection == Gf.Camera.Orthographic else "perspective"
        desc = CameraDesc(
            xform=np.array(gf.transform, dtype=np.float64),
            projection=projection,
            focal_length=float(gf.focalLength),
            horizontal_aperture=float(conformed.horizontal_aperture),
            vertical_aperture=float(conformed.vertical_aperture),
            horizontal_aperture_offset=float(gf.horizontalApertureOffset),
            vertical_aperture_offset=float(gf.verticalApertureOffset),
            near=float(clipping.min),
            far=float(clipping.max),
            f_stop=f_stop,
            focus_distance=float(gf.focusDistance),
            path=str(self.prim.GetPath()),
        )
        return desc, conformed.pixel_aspect


def default_camera(bounds: tuple[np.ndarray, np.ndarray] | None, up_axis: str,
                   width: int, height: int, pixel_aspect: float) -> CameraDesc:
    """A perspective camera (UsdGeomCamera's default lens) that sees all of `bounds`."""
    conformed = conform_aperture(DEFAULT_HORIZONTAL_APERTURE, DEFAULT_VERTICAL_APERTURE,
                                 width, height, pixel_aspect, "expandAperture")
    if bounds is None:
        center, radius = np.zeros(3), 1.0
    else:
        lo, hi = bounds
        center = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
    half_h = math.atan(0.5 * conformed.horizontal_aperture / DEFAULT_FOCAL_LENGTH)
    half_v = math.atan(0.5 * conformed.vertical_aperture / DEFAULT_FOCAL_LENGTH)
    # The bounding sphere fits inside the narrower half-angle, with a 5% margin.
    distance = 1.05 * radius / math.sin(min(half_h, half_v))
    # Look at the center from the front and a little above (20 degrees), so that ground
    # planes are not seen edge-on; the camera's -Z points at the center.
    pitch = math.radians(DEFAULT_CAMERA_PITCH)
    basis = np.array([[1.0, 0.0, 0.0],
                      [0.0, math.cos(pitch), math.sin(pitch)],
                      [0.0, -math.sin(pitch), math.cos(pitch)]])
    if up_axis == "Z":
        # Then rotate +90 degrees about X: -Z looks along +Y and +Y (up) becomes +Z.
        basis = basis @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    xform = np.eye(4)
    xform[:3, :3] = basis
    xform[3, :3] = center + distance * basis[2]
    return CameraDesc(
        xform=xform, projection="perspective", focal_length=DEFAULT_FOCAL_LENGTH,
        horizontal_aperture=conformed.horizontal_aperture,
        vertical_aperture=conformed.vertical_aperture,
        near=max(distance - 2.0 * radius, distance * 1e-3), far=distance + 2.0 * radius,
        path=None,
    )


def find_cameras(stage: Usd.Stage) -> list[Usd.Prim]:
    return [p for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
