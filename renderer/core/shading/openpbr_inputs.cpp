#include "shading/openpbr_inputs.h"

namespace tessera {

namespace {

struct Input {
  const char *name;
  float OpenPbrSurface::*f = nullptr;
  Vec3 OpenPbrSurface::*v = nullptr;
  bool OpenPbrSurface::*b = nullptr;
};

#define F(n) Input{#n, &OpenPbrSurface::n, nullptr, nullptr}
#define V(n) Input{#n, nullptr, &OpenPbrSurface::n, nullptr}
const Input kInputs[] = {
    F(base_weight), V(base_color), F(base_diffuse_roughness), F(base_metalness),
    F(specular_weight), V(specular_color), F(specular_roughness), F(specular_roughness_anisotropy),
    F(specular_ior), F(transmission_weight), V(transmission_color), F(transmission_depth),
    V(transmission_scatter), F(transmission_scatter_anisotropy), F(transmission_dispersion_scale),
    F(transmission_dispersion_abbe_number), F(subsurface_weight), V(subsurface_color), F(subsurface_radius),
    V(subsurface_radius_scale), F(subsurface_scatter_anisotropy), F(fuzz_weight), V(fuzz_color),
    F(fuzz_roughness), F(coat_weight), V(coat_color), F(coat_roughness), F(coat_roughness_anisotropy),
    F(coat_ior), F(coat_darkening), F(thin_film_weight), F(thin_film_thickness), F(thin_film_ior),
    F(emission_luminance), V(emission_color), F(geometry_opacity),
    Input{"geometry_thin_walled", nullptr, nullptr, &OpenPbrSurface::geometry_thin_walled},
    V(normal), V(coat_normal), V(tangent),
};
#undef F
#undef V
constexpr int kCount = int(sizeof(kInputs) / sizeof(kInputs[0]));

}  // namespace

int openpbr_input_index(const std::string &name) {
  std::string n = name;
  if (n == "geometry_normal") n = "normal";
  if (n == "geometry_coat_normal") n = "coat_normal";
  if (n == "geometry_tangent") n = "tangent";
  for (int i = 0; i < kCount; ++i)
    if (n == kInputs[i].name) return i;
  return -1;
}

int openpbr_input_count() { return kCount; }
int openpbr_input_components(int index) { return kInputs[index].v ? 3 : 1; }
const char *openpbr_input_name(int index) { return kInputs[index].name; }

void set_openpbr_input(OpenPbrSurface *m, int index, const float *v) {
  const Input &in = kInputs[index];
  if (in.f) m->*in.f = v[0];
  if (in.v) m->*in.v = Vec3(v[0], v[1], v[2]);
  if (in.b) m->*in.b = v[0] > 0.5f;
}

bool openpbr_input_is_emission(int index) {
  const std::string n = kInputs[index].name;
  return n == "emission_luminance" || n == "emission_color";
}

bool openpbr_input_feeds_constants(int index) {
  // Read at the shading point only (the diffuse colour and roughness, transmission's
  // tint, subsurface, fuzz, the coat's tint, emission, opacity, the frames).
  static const char *const kPointwise[] = {
      "base_diffuse_roughness", "transmission_color", "transmission_depth", "transmission_scatter",
      "transmission_scatter_anisotropy", "transmission_dispersion_scale", "transmission_dispersion_abbe_number",
      "subsurface_weight", "subsurface_color", "subsurface_radius", "subsurface_radius_scale",
      "subsurface_scatter_anisotropy", "fuzz_weight", "fuzz_color", "fuzz_roughness", "coat_color",
      "coat_darkening", "emission_luminance", "emission_color", "geometry_opacity", "geometry_thin_walled",
      "normal", "coat_normal", "tangent"};
  const std::string n = kInputs[index].name;
  for (const char *p : kPointwise)
    if (n == p) return false;
  return true;
}

}  // namespace tessera
