// What the scene's files share about Embree (scene.cpp builds the BVHs, scene_queries.cpp
// traces them, scene_lights.cpp holds the area lights' user geometry): the context the
// callbacks read, the geometry ids and the area lights' user data.
#pragma once

#include <embree3/rtcore.h>

#include <cstdint>
#include <vector>

#include "lights/light.h"

namespace tessera {

class Scene;

// Embree's context, extended with what the callbacks need to know about the ray.
struct TraceContext {
  RTCIntersectContext base;
  const Scene *scene;
  bool camera_ray;
  // Packets that mix camera and other rays mark each camera ray in its id instead.
  bool camera_ray_per_lane = false;
};
constexpr unsigned kCameraRayId = 0x80000000U;

// Instances live at geometry ID index + 1; ID 0 holds the area lights.
constexpr unsigned kLightGeometryId = 0;

// User data of the area lights' geometry: area[primID] indexes lights.
struct LightGeometryData {
  const Scene *scene;
  const std::vector<LightInstance> *lights;
  const std::vector<uint32_t> *area;
};

}  // namespace tessera
