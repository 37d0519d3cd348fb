// Entry points for the statistical tests: the sampler, BSDF and light queries one at a
// time (a scene's own lights among them), the polynomial trigonometry, and ray casts
// into a Scene. Nothing in the renderer calls them.
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <optional>
#include <cmath>
#include <stdexcept>
#include <tuple>

#include "bindings/bindings.h"
#include "lights/light.h"
#include "materials/openpbr.h"
#include "materials/preview_surface.h"
#include "math/polynomial_trig.h"
#include "sampling/sobol.h"
#include "shading/openpbr_inputs.h"
#include "shading/textures.h"

namespace tessera::bindings {

using namespace nb::literals;

namespace {

// Evaluates BSDF queries in a local frame (normal +z): for the statistical tests.
struct NoConstants {};
NoConstants constants_for(const PreviewSurface &, bool) { return {}; }
PreviewSurfaceBsdf local_bsdf(const PreviewSurface &m, const float *wo, const NoConstants &) {
  Frame f = Frame::from_normal(Vec3(0, 0, 1));
  return PreviewSurfaceBsdf(m, m.diffuse_color, f, Vec3(0, 0, 1), Vec3(wo[0], wo[1], wo[2]));
}

// An OpenPBR material's per-material constants computed once per call, as
// Scene::add_material does (`once`), or by each pair's BSDF itself, as at a point whose
// program drives their inputs.
std::optional<OpenPbrConstants> constants_for(const OpenPbrSurface &m, bool once) {
  if (!once) return std::nullopt;
  return openpbr_constants(m);
}

// An OpenPBR material in the same frame: s = +x is its tangent. A coat_normal other than
// +z tilts the coat's frame (its tangent +x made orthogonal to it), as a constant
// tangent-space coat_normal does on a surface whose uv frame is this one.
OpenPbrBsdf local_bsdf(const OpenPbrSurface &m, const float *wo, const std::optional<OpenPbrConstants> &k) {
  const Frame f{Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1)};
  const Vec3 w(wo[0], wo[1], wo[2]);
  const Vec3 cn = m.coat_normal;
  const OpenPbrConstants *kp = k ? &*k : nullptr;
  if (cn.x == 0 && cn.y == 0 && cn.z == 1) return OpenPbrBsdf(m, f, Vec3(0, 0, 1), w, kp);
  const Vec3 n = normalize(cn);
  const Vec3 s = normalize(Vec3(1, 0, 0) - n * n.x);
  return OpenPbrBsdf(m, f, Vec3(0, 0, 1), w, Frame{s, cross(n, s), n}, kp);
}

// The BSDF test entry points over either material kind.
template <class Material>
void bind_bsdf_queries(nb::module_ &m) {
  m.def(
      "bsdf_eval",
      [](const Material &mat, Samples3 wo, Samples3 wi, bool once) {
        const size_t n = wo.shape(0);
        const auto k = constants_for(mat, once);
        std::vector<float> out(3 * n);
        for (size_t i = 0; i < n; ++i) {
          const auto b = local_bsdf(mat, wo.data() + 3 * i, k);
          Vec3 f = b.eval(Vec3(wi.data()[3 * i], wi.data()[3 * i + 1], wi.data()[3 * i + 2])).total();
          out[3 * i] = f.x, out[3 * i + 1] = f.y, out[3 * i + 2] = f.z;
        }
        return to_numpy(std::move(out), {n, 3});
      },
      "material"_a, "wo"_a, "wi"_a, "material_constants"_a = true,
      "f(wo, wi) |cos theta_i| per pair. material_constants (OpenPBR): its per-material constants "
      "computed once per call, as a scene does, or (False) at every pair.");
  m.def(
      "bsdf_pdf",
      [](const Material &mat, Samples3 wo, Samples3 wi, bool once) {
        const size_t n = wo.shape(0);
        const auto k = constants_for(mat, once);
        std::vector<float> out(n);
        for (size_t i = 0; i < n; ++i) {
          const auto b = local_bsdf(mat, wo.data() + 3 * i, k);
          out[i] = b.pdf(Vec3(wi.data()[3 * i], wi.data()[3 * i + 1], wi.data()[3 * i + 2]));
        }
        return to_numpy(std::move(out), {n});
      },
      "material"_a, "wo"_a, "wi"_a, "material_constants"_a = true);
  m.def(
      "bsdf_sample",
      [](const Material &mat, Samples3 wo, Samples3 u, bool once) {
        const size_t n = wo.shape(0);
        const auto k = constants_for(mat, once);
        std::vector<float> wi(3 * n, 0), weight(3 * n, 0), pdf(n, 0);
        std::vector<uint8_t> delta(n, 0), ok(n, 0);
        for (size_t i = 0; i < n; ++i) {
          const auto b = local_bsdf(mat, wo.data() + 3 * i, k);
          BsdfSample s;
          if (!b.sample(u.data()[3 * i], {u.data()[3 * i + 1], u.data()[3 * i + 2]}, &s)) continue;
          Vec3 w = s.weight();
          wi[3 * i] = s.wi.x, wi[3 * i + 1] = s.wi.y, wi[3 * i + 2] = s.wi.z;
          weight[3 * i] = w.x, weight[3 * i + 1] = w.y, weight[3 * i + 2] = w.z;
          pdf[i] = s.pdf;
          delta[i] = s.delta;
          ok[i] = 1;
        }
        return std::make_tuple(to_numpy(std::move(wi), {n, 3}), to_numpy(std::move(weight), {n, 3}),
                               to_numpy(std::move(pdf), {n}), to_numpy(std::move(delta), {n}),
                               to_numpy(std::move(ok), {n}));
      },
      "material"_a, "wo"_a, "u"_a, "material_constants"_a = true, "(wi, f|cos|/pdf, pdf, delta, ok) per row of u = (u_lobe, u1, u2).");
  m.def(
      "bsdf_albedo",
      [](const Material &mat, Samples3 wo, bool once) {
        const size_t n = wo.shape(0);
        const auto k = constants_for(mat, once);
        std::vector<float> out(3 * n);
        for (size_t i = 0; i < n; ++i) {
          const Vec3 a = local_bsdf(mat, wo.data() + 3 * i, k).albedo();
          out[3 * i] = a.x, out[3 * i + 1] = a.y, out[3 * i + 2] = a.z;
        }
        return to_numpy(std::move(out), {n, 3});
      },
      "material"_a, "wo"_a, "material_constants"_a = true, "The albedo AOV's estimate at each wo.");
}

// Light samples of l from each p by u: (wi, Li, pdf, dist), zero where there is none
// (everywhere when l is null).
auto light_samples(const LightInstance *l, Samples3 p, Samples2 u) {
  const size_t n = p.shape(0);
  if (u.shape(0) != n) throw std::invalid_argument("p and u disagree");
  std::vector<float> wi(3 * n, 0), Li(3 * n, 0), pdf(n, 0), dist(n, 0);
  for (size_t i = 0; l && i < n; ++i) {
    LightSample s;
    Vec3 pi(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
    if (!sample_light(*l, pi, {u.data()[2 * i], u.data()[2 * i + 1]}, &s)) continue;
    wi[3 * i] = s.wi.x, wi[3 * i + 1] = s.wi.y, wi[3 * i + 2] = s.wi.z;
    Li[3 * i] = s.Li.x, Li[3 * i + 1] = s.Li.y, Li[3 * i + 2] = s.Li.z;
    pdf[i] = s.pdf;
    dist[i] = s.dist;
  }
  return std::make_tuple(to_numpy(std::move(wi), {n, 3}), to_numpy(std::move(Li), {n, 3}),
                         to_numpy(std::move(pdf), {n}), to_numpy(std::move(dist), {n}));
}

}  // namespace

void bind_test_entry_points(nb::module_ &m, nb::class_<Scene> &scene) {
  scene.def(
      "intersect",
      [](const Scene &s, Points origins, Points directions) {
        const size_t n = origins.shape(0);
        if (directions.shape(0) != n) throw std::invalid_argument("origins and directions disagree");
        std::vector<float> t(n);
        std::vector<int32_t> inst(n), tri(n);
        {
          nb::gil_scoped_release release;
          for (size_t i = 0; i < n; ++i) {
            Ray r;
            r.o = Vec3(origins.data()[3 * i], origins.data()[3 * i + 1], origins.data()[3 * i + 2]);
            r.d = normalize(Vec3(directions.data()[3 * i], directions.data()[3 * i + 1],
                                 directions.data()[3 * i + 2]));
            Hit h = s.intersect(r, false);
            bool surface = h.kind == Hit::surface;
            t[i] = surface ? h.t : kInf;
            inst[i] = surface ? int32_t(h.instance) : -1;
            tri[i] = surface ? int32_t(h.triangle) : -1;
          }
        }
        return std::make_tuple(to_numpy(std::move(t), {n}), to_numpy(std::move(inst), {n}),
                               to_numpy(std::move(tri), {n}));
      },
      "origins"_a, "directions"_a,
      "Closest surface hit per ray: (t, instance, triangle); inf/-1 where nothing is hit.");

  m.def(
      "sampler_points",
      [](uint32_t px, uint32_t py, uint32_t count, float frame, uint32_t seed, uint32_t dimensions,
         bool cached) {
        std::vector<float> out(size_t(count) * dimensions * 2);
        DimensionSeeds seeds(Sampler::pixel_seed(px, py, frame, seed));
        for (uint32_t i = 0; i < count; ++i) {
          const Sampler s = cached ? Sampler(seeds, i) : Sampler(seeds.pixel_seed(), i);
          for (uint32_t d = 0; d < dimensions; ++d) {
            Vec2 u = s.sample_2d(d);
            out[(size_t(i) * dimensions + d) * 2] = u.x;
            out[(size_t(i) * dimensions + d) * 2 + 1] = u.y;
          }
        }
        return to_numpy(std::move(out), {count, dimensions, 2});
      },
      "pixel_x"_a, "pixel_y"_a, "count"_a, "frame"_a = 1.0f, "seed"_a = 0, "dimensions"_a = 4, "cached"_a = false,
      "The renderer's 2D sample points for one pixel: (count, dimensions, 2); `cached` draws them "
      "through the per-pixel seed cache the renderer uses.");

  // Statistical-test entry points: BSDF queries in a local frame with normal +z.
  bind_bsdf_queries<PreviewSurface>(m);
  bind_bsdf_queries<OpenPbrSurface>(m);
  m.def(
      "openpbr_constants",
      [](const OpenPbrSurface &mat) {
        const OpenPbrConstants k = openpbr_constants(mat);
        std::vector<float> spec(3 * PiecewiseFresnel::kNodes), metal(3 * PiecewiseFresnel::kNodes);
        for (int i = 0; i < PiecewiseFresnel::kNodes; ++i)
          for (int c = 0; c < 3; ++c) spec[3 * i + c] = k.spec_film.node[i][c], metal[3 * i + c] = k.metal_film.node[i][c];
        const size_t nodes = PiecewiseFresnel::kNodes;
        return std::make_tuple(to_numpy(std::move(spec), {nodes, 3}), to_numpy(std::move(metal), {nodes, 3}),
                               std::make_tuple(k.film_diffuse_norm.x, k.film_diffuse_norm.y, k.film_diffuse_norm.z),
                               std::make_tuple(k.coat_return.x, k.coat_return.y, k.coat_return.z));
      },
      "material"_a,
      "OpenPbrBsdf's per-material constants: (spec film nodes (16, 3), metal film nodes (16, 3), "
      "film diffuse norm, coat return).");
  m.def(
      "openpbr_pointwise_inputs",
      [] {
        std::vector<std::string> names;
        for (int i = 0; i < openpbr_input_count(); ++i)
          if (!openpbr_input_feeds_constants(i)) names.push_back(openpbr_input_name(i));
        return names;
      },
      "The OpenPBR inputs a program may drive while the material's constants stay precomputed.");

  // Light queries, for sampling tests.
  m.def(
      "light_sample",
      [](const Light &authored, Samples3 p, Samples2 u) {
        LightInstance l;
        return light_samples(prepare_light(authored, &l) ? &l : nullptr, p, u);
      },
      "light"_a, "p"_a, "u"_a, "(wi, Li, pdf, dist) of an authored light's samples from each p (pdf 0: none).");
  m.def(
      "light_pdf",
      [](const Light &authored, Samples3 p, Samples3 wi) {
        LightInstance l;
        const size_t n = p.shape(0);
        std::vector<float> pdf(n, 0);
        if (prepare_light(authored, &l)) {
          for (size_t i = 0; i < n; ++i) {
            Vec3 pi(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
            Vec3 w(wi.data()[3 * i], wi.data()[3 * i + 1], wi.data()[3 * i + 2]);
            float t = kInf;
            if (!is_infinite(l) && !intersect_light(l, pi, w, 0, kInf, &t)) continue;
            pdf[i] = light_pdf(l, pi, w, t);
          }
        }
        return to_numpy(std::move(pdf), {n});
      },
      "light"_a, "p"_a, "wi"_a, "Solid-angle pdf of sampling wi from p (0 where wi misses the light).");
  m.def(
      "light_radiance",
      [](const Light &authored, Samples3 p, Samples3 wi) {
        LightInstance l;
        const size_t n = p.shape(0);
        if (wi.shape(0) != n) throw std::invalid_argument("p and wi disagree");
        std::vector<float> Le(3 * n, 0);
        if (prepare_light(authored, &l)) {
          for (size_t i = 0; i < n; ++i) {
            Vec3 pi(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
            Vec3 w(wi.data()[3 * i], wi.data()[3 * i + 1], wi.data()[3 * i + 2]);
            float t = kInf;
            if (!is_infinite(l) && !intersect_light(l, pi, w, 0, kInf, &t)) continue;
            Vec3 v = light_radiance(l, pi, w, t);
            Le[3 * i] = v.x, Le[3 * i + 1] = v.y, Le[3 * i + 2] = v.z;
          }
        }
        return to_numpy(std::move(Le), {n, 3});
      },
      "light"_a, "p"_a, "wi"_a, "Radiance arriving at p from direction wi (0 where wi misses the light).");
  // The scene's own lights, as commit() built them (emissive triangles included).
  scene.def(
      "light_sample",
      [](const Scene &s, uint32_t light, Samples3 p, Samples2 u) {
        return light_samples(&s.lights().at(light), p, u);
      },
      "light"_a, "p"_a, "u"_a, "(wi, Li, pdf, dist) of the scene's light `light`'s samples from each p (pdf 0: none).");
  scene.def(
      "light_pdf",
      [](const Scene &s, uint32_t light, Samples3 p, Samples3 wi) {
        const LightInstance &l = s.lights().at(light);
        const size_t n = p.shape(0);
        if (wi.shape(0) != n) throw std::invalid_argument("p and wi disagree");
        std::vector<float> pdf(n, 0);
        for (size_t i = 0; i < n; ++i) {
          Ray r;
          r.o = Vec3(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
          r.d = Vec3(wi.data()[3 * i], wi.data()[3 * i + 1], wi.data()[3 * i + 2]);
          // What the path tracer finds along a BSDF-sampled direction.
          const Hit h = s.intersect(r, false);
          const bool reaches = h.kind == Hit::light     ? h.light_index == light
                               : h.kind == Hit::surface ? s.triangle_light(h.instance, h.triangle) == int32_t(light)
                                                        : is_infinite(l);
          if (reaches) pdf[i] = light_pdf(l, r.o, r.d, h.t);
        }
        return to_numpy(std::move(pdf), {n});
      },
      "light"_a, "p"_a, "wi"_a,
      "Solid-angle pdf of the scene's light `light` for the ray from p along wi (0 where the ray meets "
      "something else first).");
  m.def(
      "polynomial_trig",
      [](Floats x) {
        const size_t n = x.shape(0);
        std::vector<float> s(n), c(n), a(n);
        for (size_t i = 0; i < n; ++i) {
          sincos_nonnegative<ScalarMath>(x.data()[i], &s[i], &c[i]);
          a[i] = asin_unit<ScalarMath>(std::min(1.0f, std::fabs(x.data()[i])));
        }
        return std::make_tuple(to_numpy(std::move(s), {n}), to_numpy(std::move(c), {n}), to_numpy(std::move(a), {n}));
      },
      "x"_a, "(sin x, cos x, asin min(1, |x|)) by math/polynomial_trig.h, for x >= 0.");
  m.def(
      "texture_lookups",
      [](const std::string &path, const std::string &wrap_s, const std::string &wrap_t,
         nb::ndarray<const float, nb::shape<-1, 6>, nb::c_contig, nb::device::cpu> queries, bool anisotropic) {
        const TextureRef ref(path, parse_texture_wrap(wrap_s), parse_texture_wrap(wrap_t));
        const size_t n = queries.shape(0);
        std::vector<float> out(4 * n, 0.0f);
        for (size_t i = 0; i < n; ++i) {
          const float *q = queries.data() + 6 * i;
          if (!ref.lookup(q[0], q[1], q[2], q[3], q[4], q[5], &out[4 * i], anisotropic))
            out[4 * i] = out[4 * i + 1] = out[4 * i + 2] = out[4 * i + 3] = std::nanf("");
        }
        return std::make_tuple(to_numpy(std::move(out), {n, 4}), ref.resident());
      },
      "path"_a, "wrap_s"_a, "wrap_t"_a, "queries"_a, "anisotropic"_a = true,
      "rgba of TextureRef::lookup at USD st for rows (s, t, ds/dx, dt/dx, ds/dy, dt/dy) (NaN where it "
      "fails), and whether the file was resident.");
}

}  // namespace tessera::bindings
