// The boundary structs: value types the delegate fills field by field, or by keyword
// (`_core.Light(kind=..., radius=...)`).
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>

#include <functional>
#include <map>
#include <string>

#include "bindings/bindings.h"
#include "camera/camera.h"
#include "integrator/render.h"
#include "lights/light.h"
#include "materials/openpbr.h"
#include "materials/preview_surface.h"
#include "volumes/volume.h"

namespace tessera::bindings {

using namespace nb::literals;

namespace {

// Keyword construction for the boundary structs: every field settable by name.
template <class T>
class Fields {
 public:
  explicit Fields(nb::class_<T> &cls) : cls_(cls) {}
  template <class V>
  Fields &scalar(const char *name, V T::*member) {
    cls_.def_rw(name, member);
    setters_[name] = [member](T &t, nb::handle h) { t.*member = nb::cast<V>(h); };
    return *this;
  }
  Fields &vec3(const char *name, Vec3 T::*member) {
    cls_.def_prop_rw(
        name, [member](const T &t) { Vec3 v = t.*member; return std::array<float, 3>{v.x, v.y, v.z}; },
        [member](T &t, std::array<float, 3> v) { t.*member = Vec3(v[0], v[1], v[2]); });
    setters_[name] = [member](T &t, nb::handle h) {
      auto v = nb::cast<std::array<float, 3>>(h);
      t.*member = Vec3(v[0], v[1], v[2]);
    };
    return *this;
  }
  Fields &matrix(const char *name, double (T::*member)[16]) {
    auto set = [member](T &t, nb::handle h) {
      auto m = nb::cast<Matrix>(h);
      for (int i = 0; i < 16; ++i) (t.*member)[i] = m.data()[i];
    };
    cls_.def_prop_rw(
        name,
        [member](const T &t) {
          std::vector<double> v((t.*member), (t.*member) + 16);
          return to_numpy(std::move(v), {4, 4});
        },
        [set](T &t, nb::handle h) { set(t, h); });
    setters_[name] = set;
    return *this;
  }
  // A field with its own conversions: get(const T &) -> object, set(T &, handle).
  template <class Get, class Set>
  Fields &property(const char *name, Get get, Set set) {
    cls_.def_prop_rw(name, get, [set](T &t, nb::handle h) { set(t, h); }, nb::for_setter(nb::arg("value").none()));
    setters_[name] = set;
    return *this;
  }
  void finish() {
    auto setters = setters_;
    cls_.def("__init__", [setters](T *self, nb::kwargs kwargs) {
      new (self) T();
      for (auto [key, value] : kwargs) {
        std::string k = nb::cast<std::string>(key);
        auto it = setters.find(k);
        if (it == setters.end()) throw nb::type_error(("unknown field '" + k + "'").c_str());
        it->second(*self, value);
      }
    });
  }

 private:
  nb::class_<T> &cls_;
  std::map<std::string, std::function<void(T &, nb::handle)>> setters_;
};

using TextureArray = nb::ndarray<const float, nb::shape<-1, -1, 3>, nb::c_contig, nb::device::cpu>;

// Light.texture: float32 (H, W, 3) in the rendering space, or None. The image is copied
// into a LightTexture (its sampling distribution built there) that lights share.
nb::object light_texture_get(const Light &l) {
  if (!l.texture) return nb::none();
  std::vector<float> texels = l.texture->texels();
  return nb::cast(to_numpy(std::move(texels), {size_t(l.texture->height()), size_t(l.texture->width()), 3}));
}

void light_texture_set(Light &l, nb::handle h) {
  if (h.is_none()) {
    l.texture.reset();
    return;
  }
  TextureArray a;
  if (!nb::try_cast(h, a)) throw nb::type_error("Light.texture: a C-contiguous float32 (H, W, 3) array, or None");
  if (a.shape(0) == 0 || a.shape(1) == 0) throw nb::value_error("Light.texture: an empty image");
  const int height = int(a.shape(0)), width = int(a.shape(1));
  const float *data = a.data();
  std::shared_ptr<const LightTexture> texture;
  {
    nb::gil_scoped_release release;
    texture = std::make_shared<const LightTexture>(data, width, height);
  }
  l.texture = std::move(texture);
}

}  // namespace

void bind_structs(nb::module_ &m) {
  nb::enum_<LightKind>(m, "LightKind")
      .value("distant", LightKind::distant)
      .value("sphere", LightKind::sphere)
      .value("rect", LightKind::rect)
      .value("disk", LightKind::disk)
      .value("cylinder", LightKind::cylinder)
      .value("dome", LightKind::dome);

  nb::class_<PreviewSurface> ps(m, "PreviewSurface");
  Fields<PreviewSurface>(ps)
      .vec3("diffuse_color", &PreviewSurface::diffuse_color)
      .vec3("emissive_color", &PreviewSurface::emissive_color)
      .scalar("use_specular_workflow", &PreviewSurface::use_specular_workflow)
      .vec3("specular_color", &PreviewSurface::specular_color)
      .scalar("metallic", &PreviewSurface::metallic)
      .scalar("roughness", &PreviewSurface::roughness)
      .scalar("clearcoat", &PreviewSurface::clearcoat)
      .scalar("clearcoat_roughness", &PreviewSurface::clearcoat_roughness)
      .scalar("opacity", &PreviewSurface::opacity)
      .scalar("opacity_threshold", &PreviewSurface::opacity_threshold)
      .scalar("ior", &PreviewSurface::ior)
      .vec3("normal", &PreviewSurface::normal)
      .scalar("use_vertex_color", &PreviewSurface::use_vertex_color)
      .finish();
  nb::class_<OpenPbrSurface> op(m, "OpenPbrSurface");
  Fields<OpenPbrSurface>(op)
      .scalar("base_weight", &OpenPbrSurface::base_weight)
      .vec3("base_color", &OpenPbrSurface::base_color)
      .scalar("base_diffuse_roughness", &OpenPbrSurface::base_diffuse_roughness)
      .scalar("base_metalness", &OpenPbrSurface::base_metalness)
      .scalar("specular_weight", &OpenPbrSurface::specular_weight)
      .vec3("specular_color", &OpenPbrSurface::specular_color)
      .scalar("specular_roughness", &OpenPbrSurface::specular_roughness)
      .scalar("specular_roughness_anisotropy", &OpenPbrSurface::specular_roughness_anisotropy)
      .scalar("specular_ior", &OpenPbrSurface::specular_ior)
      .scalar("transmission_weight", &OpenPbrSurface::transmission_weight)
      .vec3("transmission_color", &OpenPbrSurface::transmission_color)
      .scalar("transmission_depth", &OpenPbrSurface::transmission_depth)
      .vec3("transmission_scatter", &OpenPbrSurface::transmission_scatter)
      .scalar("transmission_scatter_anisotropy", &OpenPbrSurface::transmission_scatter_anisotropy)
      .scalar("transmission_dispersion_scale", &OpenPbrSurface::transmission_dispersion_scale)
      .scalar("transmission_dispersion_abbe_number", &OpenPbrSurface::transmission_dispersion_abbe_number)
      .scalar("subsurface_weight", &OpenPbrSurface::subsurface_weight)
      .vec3("subsurface_color", &OpenPbrSurface::subsurface_color)
      .scalar("subsurface_radius", &OpenPbrSurface::subsurface_radius)
      .vec3("subsurface_radius_scale", &OpenPbrSurface::subsurface_radius_scale)
      .scalar("subsurface_scatter_anisotropy", &OpenPbrSurface::subsurface_scatter_anisotropy)
      .scalar("fuzz_weight", &OpenPbrSurface::fuzz_weight)
      .vec3("fuzz_color", &OpenPbrSurface::fuzz_color)
      .scalar("fuzz_roughness", &OpenPbrSurface::fuzz_roughness)
      .scalar("coat_weight", &OpenPbrSurface::coat_weight)
      .vec3("coat_color", &OpenPbrSurface::coat_color)
      .scalar("coat_roughness", &OpenPbrSurface::coat_roughness)
      .scalar("coat_roughness_anisotropy", &OpenPbrSurface::coat_roughness_anisotropy)
      .scalar("coat_ior", &OpenPbrSurface::coat_ior)
      .scalar("coat_darkening", &OpenPbrSurface::coat_darkening)
      .scalar("thin_film_weight", &OpenPbrSurface::thin_film_weight)
      .scalar("thin_film_thickness", &OpenPbrSurface::thin_film_thickness)
      .scalar("thin_film_ior", &OpenPbrSurface::thin_film_ior)
      .scalar("emission_luminance", &OpenPbrSurface::emission_luminance)
      .vec3("emission_color", &OpenPbrSurface::emission_color)
      .scalar("geometry_opacity", &OpenPbrSurface::geometry_opacity)
      .scalar("geometry_thin_walled", &OpenPbrSurface::geometry_thin_walled)
      .vec3("normal", &OpenPbrSurface::normal)
      .vec3("coat_normal", &OpenPbrSurface::coat_normal)
      .vec3("tangent", &OpenPbrSurface::tangent)
      .finish();

  nb::class_<Light> light(m, "Light");
  Fields<Light>(light)
      .scalar("kind", &Light::kind)
      .matrix("xform", &Light::xform)
      .vec3("radiance", &Light::radiance)
      .scalar("normalize", &Light::normalize)
      .scalar("radius", &Light::radius)
      .scalar("width", &Light::width)
      .scalar("height", &Light::height)
      .scalar("length", &Light::length)
      .scalar("angle", &Light::angle)
      .scalar("treat_as_point", &Light::treat_as_point)
      .scalar("diffuse", &Light::diffuse)
      .scalar("specular", &Light::specular)
      .scalar("camera_visible", &Light::camera_visible)
      .scalar("prim_id", &Light::prim_id)
      .property("texture", light_texture_get, light_texture_set)
      .finish();

  nb::class_<Camera> cam(m, "Camera");
  Fields<Camera>(cam)
      .matrix("xform", &Camera::xform)
      .scalar("orthographic", &Camera::orthographic)
      .scalar("focal_length", &Camera::focal_length)
      .scalar("horizontal_aperture", &Camera::horizontal_aperture)
      .scalar("vertical_aperture", &Camera::vertical_aperture)
      .scalar("horizontal_aperture_offset", &Camera::horizontal_aperture_offset)
      .scalar("vertical_aperture_offset", &Camera::vertical_aperture_offset)
      .scalar("near", &Camera::near)
      .scalar("far", &Camera::far)
      .scalar("f_stop", &Camera::f_stop)
      .scalar("focus_distance", &Camera::focus_distance)
      .finish();

  nb::class_<RenderSettings> rs(m, "RenderSettings");
  Fields<RenderSettings>(rs)
      .scalar("width", &RenderSettings::width)
      .scalar("height", &RenderSettings::height)
      .scalar("samples", &RenderSettings::samples)
      .scalar("max_depth", &RenderSettings::max_depth)
      .scalar("roulette_depth", &RenderSettings::roulette_depth)
      .scalar("clamp_indirect", &RenderSettings::clamp_indirect)
      .scalar("seed", &RenderSettings::seed)
      .scalar("frame", &RenderSettings::frame)
      .scalar("filter", &RenderSettings::filter)
      .scalar("filter_width", &RenderSettings::filter_width)
      .scalar("threads", &RenderSettings::threads)
      .scalar("path_stream", &RenderSettings::path_stream)
      .finish();

  nb::class_<VolumeShader> vs(m, "VolumeShader");
  Fields<VolumeShader>(vs)
      .scalar("density", &VolumeShader::density)
      .vec3("scattering", &VolumeShader::scattering)
      .vec3("absorption", &VolumeShader::absorption)
      .vec3("emission", &VolumeShader::emission)
      .scalar("blackbody", &VolumeShader::blackbody)
      .scalar("temperature_scale", &VolumeShader::temperature_scale)
      .scalar("anisotropy", &VolumeShader::anisotropy)
      .finish();
}

}  // namespace tessera::bindings
