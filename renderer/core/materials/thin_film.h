// Thin-film interference on a specular Fresnel: the Airy reflectance of a film between an
// ambient medium and a substrate, integrated over the visible spectrum in closed form as
// Belcour & Barla 2017 ("A Practical Extension to Microfacet Theory for the Modeling of
// Varying Iridescence") do: the reflectance's Fourier series in the optical path
// difference, its terms m = 0..3 weighed by the Fourier transforms of Gaussian fits of
// the CIE XYZ matching functions (so thick films fade to the incoherent sum instead of
// aliasing), then XYZ to RGB as MaterialX's mx_fresnel_airy does (CIE RGB, illuminant E:
// a film-less grey stays grey). Polarisations are averaged.
#pragma once

#include "materials/piecewise_fresnel.h"
#include "math/vec.h"

namespace tessera {

struct ThinFilm {
  float ambient_ior = 1;    // the medium above the film (air, or a coat)
  float film_ior = 1.4f;    // raised to the ambient's where below it (as MaterialX)
  float thickness_nm = 500;
};

// The film over a dielectric of index `substrate_ior` (absolute), at cos_theta in the
// ambient medium.
Vec3 thin_film_dielectric(const ThinFilm &film, float substrate_ior, float cos_theta);

// The film over OpenPBR's F82-tint metal: the substrate's reflectance is the F82 Fresnel
// (F0 = f0, tint b: Schlick(f0) - b mu (1 - mu)^6) at the angle inside the film, its phase
// that of a dielectric of the IOR Schlick's f0 gives (MaterialX's generalized_schlick
// thin film).
Vec3 thin_film_f82(const ThinFilm &film, Vec3 f0, Vec3 b, float cos_theta);

// Either, at the PiecewiseFresnel nodes.
PiecewiseFresnel thin_film_dielectric_nodes(const ThinFilm &film, float substrate_ior);
PiecewiseFresnel thin_film_f82_nodes(const ThinFilm &film, Vec3 f0, Vec3 b);

}  // namespace tessera
