#include "integrator/path_tracer.h"

#include <algorithm>
#include <cmath>

#include "integrator/shading_frame.h"
#include "integrator/surface_bsdf.h"
#include "integrator/vertex.h"
#include "sampling/rng.h"
#include "sampling/warp.h"
#include "volumes/phase.h"
#include "volumes/tracking.h"

namespace tessera {

namespace {

// An OpenPBR frame turned about its normal so that s is the tangent (the `tangent`
// input in the uv frame: dP/du, the bitangent on dP/dv's side), for anisotropic lobes.
Frame tangent_frame(const SurfacePoint &sp, const Frame &f, Vec3 tangent) {
  Vec3 t = sp.dpdu - f.n * dot(sp.dpdu, f.n);
  if (!(length_squared(t) > 0)) return f;  // no uvs: the frame's own tangent
  t = normalize(t);
  Vec3 b = cross(f.n, t);
  if (dot(b, sp.dpdv) < 0) b = -b;
  Vec3 x = t * tangent.x + b * tangent.y;
  if (!(length_squared(x) > 1e-12f) || !is_finite(x)) x = t;
  x = normalize(x);
  return Frame{x, cross(f.n, x), f.n};
}

// The hit's emission, shading frame and BSDF, by material kind.
struct ShadedHit {
  Vec3 emission;
  Frame frame;
  SurfaceBsdf bsdf;
};

ShadedHit shade_hit(const Scene &scene, const Hit &hit, const SurfacePoint &sp, const Ray &ray, float cone_width,
                    bool anisotropic) {
  const Vec3 wo = -ray.d;
  // A material with a shading program is evaluated here; the others are read as they are.
  const ShadingProgram *program = scene.program(sp.material);
  if (const OpenPbrSurface *constant = scene.openpbr(sp.material)) {
    const OpenPbrSurface m = program ? shade_openpbr(scene, hit, sp, ray.d, cone_width, anisotropic) : *constant;
    Frame frame = shading_frame(sp, m.normal, wo);
    if (m.specular_roughness_anisotropy > 0 || m.coat_roughness_anisotropy > 0)
      frame = tangent_frame(sp, frame, m.tangent);
    // The coat shades with coat_normal, mapped as `normal` is (its own tangent frame).
    const bool own_coat = m.coat_weight > 0 && (m.coat_normal.x != m.normal.x || m.coat_normal.y != m.normal.y ||
                                                m.coat_normal.z != m.normal.z);
    // The film's Fresnel nodes and the coat's return, computed once per material where
    // no program drives their inputs (null: the BSDF computes them here).
    const OpenPbrConstants *k = scene.openpbr_constants(sp.material);
    if (!own_coat) return {m.emission_radiance(), frame, SurfaceBsdf(OpenPbrBsdf(m, frame, sp.ng, wo, k))};
    Frame coat = shading_frame(sp, m.coat_normal, wo);
    if (m.coat_roughness_anisotropy > 0) coat = tangent_frame(sp, coat, m.tangent);
    return {m.emission_radiance(), frame, SurfaceBsdf(OpenPbrBsdf(m, frame, sp.ng, wo, coat, k))};
  }
  const PreviewSurface shaded = program ? shade(scene, hit, sp, ray.d, cone_width, anisotropic) : PreviewSurface{};
  const PreviewSurface &mat = program ? shaded : scene.material(sp.material);
  const Vec3 base_color = mat.use_vertex_color ? sp.vertex_color : mat.diffuse_color;
  const Frame frame = shading_frame(sp, mat.normal, wo);
  return {mat.emissive_color, frame, SurfaceBsdf(PreviewSurfaceBsdf(mat, base_color, frame, sp.ng, wo))};
}

// Whether the path ends by Russian roulette at the bounce after `depth` (vertex.h).
bool roulette_ends_path(const IntegratorSettings &settings, const Sampler &sampler, int depth, uint32_t dim,
                        Vec3 *beta, Vec3 *beta_before) {
  return depth + 1 >= settings.roulette_depth &&
         ends_by_roulette<ScalarMath>(sampler.sample_1d(dim + 4), beta, beta_before);
}

// Next-event estimation's light sample from p, with the light's selection probability.
// The light is chosen with the position sample's first coordinate, which is then remapped
// for the position: one 2D draw stratifies the choice and the point together.
const LightInstance *sample_one_light(const Scene &scene, const Sampler &sampler, uint32_t dim, Vec3 p,
                                      float *pmf, LightSample *ls) {
  Vec2 u = sampler.sample_2d(dim);
  const uint32_t index = scene.light_table().sample(u.x, pmf, &u.x);
  const LightInstance &l = scene.lights()[index];
  if (!scene.sample_scene_light(index, p, u, ls) || !(ls->pdf > 0) || is_black(ls->Li)) return nullptr;
  return &l;
}

}  // namespace

void record(PathSample &s, int bounce, Vec3 v, bool volume, float clamp_indirect) {
  if (clamp_indirect > 0) v = limit_indirect<ScalarMath>(v, bounce >= 2, clamp_indirect);
  s.L += v;
  if (volume) s.volume += v;
  if (bounce == 0)
    s.emission += v;
  else if (bounce == 1)
    s.direct += v;
  else
    s.indirect += v;
}

void record_first_hit(PathSample &out, const CameraModel &camera, const SurfacePoint &sp, const Instance &inst,
                      Vec3 albedo) {
  record_coverage(out);
  out.depth = camera.view_depth(sp.p);
  out.normal = sp.ns;
  out.position = sp.p;
  out.albedo = albedo;
  out.prim_id = float(inst.prim_id);
  out.instance_id = float(inst.instance_id);
}

bool advance_path(const Scene &scene, const CameraModel &camera, const IntegratorSettings &settings,
                  const Hit &hit, PathState &st) {
  const LightInstance *lights = scene.lights().data();
  const AliasTable &table = scene.light_table();
  const VolumeSet volumes = scene.volume_set();
  const Sampler &sampler = st.sampler;
  Ray &ray = st.ray;
  Vec3 &beta = st.beta, &beta_before = st.beta_before, &w_diffuse = st.w_diffuse, &w_specular = st.w_specular;
  Vec3 &segment_weight = st.segment_weight;
  PathSample &out = st.out;
  Rng &rng = st.rng;
  const int depth = st.depth;
  // The next vertex is one bounce deeper unless the ray passed through a light.
  ++st.depth;

  // Emission found by the ray, weighted against having sampled it as a light.
  auto emitted = [&](const LightInstance &l, uint32_t index, Vec3 Le, float dist) {
    if (is_black(Le)) return;
    float w = 1;
    if (!st.delta_bounce && depth > 0) {
      float light_pdf_sa = table.pmf(index) * light_pdf(l, st.prev_p, ray.d, dist);
      w = power_heuristic(st.bsdf_pdf, light_pdf_sa);
    }
    Vec3 weight = depth == 0 ? beta
                             : beta_before * (w_diffuse * l.diffuse + w_specular * l.specular) * segment_weight;
    record(out, depth, weight * Le * w, st.volume_path, settings.clamp_indirect);
  };

  if (!volumes.empty()) {
    Vec3 emitted(0);
    const float t_end = hit.kind == Hit::none ? kInf : hit.t;
    MediumEvent ev = sample_free_flight(volumes, ray.o, ray.d, ray.tmin, t_end, rng, &emitted);
    if (!is_black(emitted)) record(out, depth, beta * emitted, st.volume_path || depth == 0, settings.clamp_indirect);
    if (ev.kind == MediumEvent::absorb) return false;
    beta = beta * ev.weight;
    segment_weight = segment_weight * ev.weight;
    if (ev.kind == MediumEvent::scatter) {
      if (depth == 0) {
        st.volume_path = true;
        out.alpha = 1;
      }
      if (depth >= settings.max_depth) return false;
      const Vec3 wo = -ray.d;
      const uint32_t dim = kFirstPathDimension + kDimensionsPerBounce * uint32_t(depth);
      // Next-event estimation from inside the medium, MIS against phase sampling.
      if (!table.empty()) {
        float pmf;
        LightSample ls;
        if (const LightInstance *light = sample_one_light(scene, sampler, dim + 1, ev.p, &pmf, &ls)) {
          const LightInstance &l = *light;
          const float phase = henyey_greenstein(dot(wo, ls.wi), ev.anisotropy);
          float tmax = std::isinf(ls.dist) ? kInf : ls.dist * (1 - 1e-4f);
          if (phase > 0 && !scene.occluded(ev.p, ls.wi, tmax)) {
            Vec3 T = transmittance(volumes, ev.p, ls.wi, 0, tmax, rng);
            float w = ls.delta ? 1 : power_heuristic(pmf * ls.pdf, phase);
            record(out, depth + 1, beta * ls.Li * T * (phase * l.diffuse * w / (pmf * ls.pdf)), st.volume_path,
                   settings.clamp_indirect);
          }
        }
      }
      float phase_pdf;
      Vec3 wi = sample_henyey_greenstein(wo, ev.anisotropy, sampler.sample_2d(dim + 3), &phase_pdf);
      beta_before = beta;
      w_diffuse = Vec3(1);  // the phase function is sampled exactly: f / pdf = 1
      w_specular = Vec3(0);
      st.delta_bounce = false;
      st.bsdf_pdf = phase_pdf;
      st.prev_p = ev.p;
      st.cone_width = cone_width_at<ScalarMath>(st.cone_width, st.cone_spread, length(ev.p - ray.o));
      st.cone_spread = cone_spread_after_bounce<ScalarMath>(st.cone_spread, phase_pdf, false);
      if (roulette_ends_path(settings, sampler, depth, dim, &beta, &beta_before)) return false;
      ray.o = ev.p;
      ray.d = wi;
      ray.tmin = 0;
      ray.tmax = kInf;
      st.passes_through_lights = 0;
      segment_weight = Vec3(1);
      return true;
    }
  }

  if (hit.kind == Hit::none) {
    for (uint32_t index : scene.infinite_lights()) {
      const LightInstance &l = lights[index];
      if (depth == 0 && !l.camera_visible) continue;
      emitted(l, index, light_radiance(l, ray.o, ray.d, kInf), kInf);
    }
    return false;
  }

  if (hit.kind == Hit::light) {
    const LightInstance &l = lights[hit.light_index];
    emitted(l, hit.light_index, light_radiance(l, ray.o, ray.d, hit.t), hit.t);
    // Lights cast no shadows, so they do not stop paths either: continue behind it.
    if (++st.passes_through_lights > 16) return false;
    ray.tmin = hit.t * (1 + 1e-5f) + 1e-6f;
    st.depth = depth;
    return true;
  }

  const SurfacePoint sp = scene.surface_point(ray, hit);
  const float cone_width = cone_width_at<ScalarMath>(st.cone_width, st.cone_spread, hit.t);
  const Instance &inst = scene.instance(hit.instance);
  const ShadedHit shaded = shade_hit(scene, hit, sp, ray, cone_width, st.delta_bounce);
  const Frame &frame = shaded.frame;
  const SurfaceBsdf &bsdf = shaded.bsdf;

  if (!is_black(shaded.emission) && (sp.front || inst.double_sided)) {
    int32_t index = scene.triangle_light(hit.instance, hit.triangle);
    if (index >= 0) {
      emitted(lights[index], uint32_t(index), shaded.emission, hit.t);
    } else {
      record(out, depth, beta * shaded.emission, st.volume_path, settings.clamp_indirect);
    }
  }
  if (depth == 0) {
    if (settings.surface_aovs) {
      // The normal AOV is the shading normal with the `normal` input applied.
      SurfacePoint first = sp;
      first.ns = frame.n;
      record_first_hit(out, camera, first, inst, bsdf.albedo());
    } else {
      record_coverage(out);
    }
  }
  if (depth >= settings.max_depth) return false;

  // This bounce's dimensions sit at fixed offsets; each is drawn only where it is used.
  const uint32_t dim = kFirstPathDimension + kDimensionsPerBounce * uint32_t(depth);

  // Next-event estimation.
  if (!table.empty() && bsdf.has_non_delta_lobe()) {
    float pmf;
    LightSample ls;
    if (const LightInstance *light = sample_one_light(scene, sampler, dim + 1, sp.p, &pmf, &ls)) {
      const LightInstance &l = *light;
      float bsdf_pdf_light;
      BsdfValue f = bsdf.eval(ls.wi, &bsdf_pdf_light);
      const Vec3 f_lit = f.lit(l.diffuse, l.specular);
      if (!is_black(f_lit)) {
        Vec3 o = offset_origin<ScalarMath>(sp.p, sp.ng, ls.wi);
        const float tmax = shadow_ray_tmax<ScalarMath>(sp.p, ls.wi, ls.dist, o);
        if (!scene.occluded(o, ls.wi, tmax)) {
          const Vec3 T = volumes.empty() ? Vec3(1) : transmittance(volumes, o, ls.wi, 0, tmax, rng);
          record(out, depth + 1,
                 light_sample_contribution<ScalarMath>(beta, f_lit, ls.Li, T, pmf, ls.pdf, ls.delta, bsdf_pdf_light),
                 st.volume_path, settings.clamp_indirect);
        }
      }
    }
  }

  BsdfSample bs;
  const float u_lobe = bsdf.uses_lobe_sample() ? sampler.sample_1d(dim + 2) : 0.5f;
  if (!bsdf.sample(u_lobe, sampler.sample_2d(dim + 3), &bs)) return false;
  Vec3 weight = bs.weight();
  if (is_black(weight) || !is_finite(weight)) return false;
  beta_before = beta;
  w_diffuse = bs.weight_diffuse;
  w_specular = bs.weight_specular;
  beta = beta * weight;
  st.delta_bounce = bs.delta;
  st.bsdf_pdf = bs.pdf;
  st.prev_p = sp.p;
  st.cone_width = cone_width;
  st.cone_spread = cone_spread_after_bounce<ScalarMath>(st.cone_spread, bs.pdf, bs.delta);

  if (roulette_ends_path(settings, sampler, depth, dim, &beta, &beta_before)) return false;
  ray.o = offset_origin<ScalarMath>(sp.p, sp.ng, bs.wi);
  ray.d = bs.wi;
  ray.tmin = 0;
  ray.tmax = kInf;
  st.passes_through_lights = 0;
  segment_weight = Vec3(1);
  return true;
}

PathSample trace_path(const Scene &scene, const CameraModel &camera, Ray ray, const Sampler &sampler,
                      const IntegratorSettings &settings, const Hit *camera_hit) {
  PathState st(scene, ray, sampler, camera.pixel_cone());
  Hit hit = camera_hit ? *camera_hit : scene.intersect(st.ray, true);
  while (advance_path(scene, camera, settings, hit, st)) hit = scene.intersect(st.ray, st.depth == 0);
  return st.out;
}

}  // namespace tessera
